"""The project's exception hierarchy: every error raised on purpose derives from `WlEnvsError`."""

from __future__ import annotations

from collections.abc import Iterable


class WlEnvsError(Exception):
    """Base class of every error this project raises on purpose."""


class UnknownNameError(WlEnvsError, KeyError):
    """A name (scenario, terrain, gait, joint, ...) that is not registered.

    The message lists the names that would have been accepted.
    """

    def __init__(self, kind: str, name: object, valid: Iterable[str]):
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid {kind}s are: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would otherwise print the repr of the message
        return self.args[0]


class ConfigError(WlEnvsError, ValueError):
    """A parameter outside its accepted range, of the wrong shape, or inconsistent with others."""


class TrajectoryFormatError(WlEnvsError, ValueError):
    """A Trajectory file or array that does not match the documented format."""


class PlanningError(WlEnvsError, RuntimeError):
    """A trajectory optimization that did not converge, or whose solution fails the feasibility
    check.

    Attributes:
        status: the solver's return status (e.g. IPOPT's "Maximum_CpuTime_Exceeded"), or
            "Check_Failed" for a converged solve whose plan fails the check.
        last_iterate: the decision vector where the solver stopped.
        stats: the solver statistics.
        violations: the feasibility check of that iterate ({family: largest violation}; empty
            when it was not checked) and `failed`, the families over their tolerance.
        trajectory: that iterate sampled as a `Trajectory` (None when it was not), to inspect or
            to start another solve from.
    """

    def __init__(
        self,
        message: str,
        status: str = "",
        last_iterate=None,
        stats: dict | None = None,
        violations: dict | None = None,
        failed: tuple[str, ...] = (),
        trajectory=None,
    ):
        super().__init__(message)
        self.status, self.last_iterate, self.stats = status, last_iterate, stats or {}
        self.violations, self.failed, self.trajectory = violations or {}, tuple(failed), trajectory
