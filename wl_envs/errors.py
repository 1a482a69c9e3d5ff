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
    """A trajectory optimization that did not converge.

    Attributes:
        status: the solver's return status (e.g. IPOPT's "Maximum_CpuTime_Exceeded").
        last_iterate: the decision vector where the solver stopped.
        stats: the solver statistics.
    """

    def __init__(self, message: str, status: str = "", last_iterate=None, stats: dict | None = None):
        super().__init__(message)
        self.status, self.last_iterate, self.stats = status, last_iterate, stats or {}
