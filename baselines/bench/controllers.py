"""The controllers the benchmark can score: the built-in ones by name, and any user's factory.

A controller is a factory ``env -> policy``; the policy offers SB3's
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` and
``reset()`` (`controllers.policy`), and optionally ``info() -> dict`` of counters and timings that
land in the episode's row. A *spec* names a controller in a way every worker process can resolve:

- a built-in name (`CONTROLLERS`): ``expert``, ``expert_wheels`` (the expert with the wheel-aware
  MPC, `controllers.mpc.MpcConfig.model`), ``wbc_only``, ``learned_reference``, ``expert_pd``
  (the expert's answers as 50 Hz pd actions, `baselines.imitation.teacher`), ``bc``, ``dagger``
  (`baselines.imitation`) and ``ppo`` (`baselines.rl.ppo`), the last four on their shipped
  checkpoints' scenarios;
- ``module.path:attribute``, an importable factory (``mypkg.policies:make_policy``);
- ``name=module.path:attribute``, the same shown as ``name`` in the tables.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.scenarios import parse_scenario


def _wbc_only(env):
    from baselines.wbc_only import WbcOnlyPolicy

    return WbcOnlyPolicy(env)


def _expert(env):
    from controllers.expert import ExpertPolicy

    return ExpertPolicy(env)


def _expert_wheels(env):
    """The wheel-aware expert. It compensates loop delays from 7.5 ms on (3 ticks; the others
    from 10 ms, `WbcConfig.delay_min_s`): on the table's Gap `to` · actuator seed 4 a 7.5 ms
    transport delay left uncompensated let its rolling feedback run the front wheels at 50-86
    rad/s (17 planned) after the landing, 0.33 m past the goal; compensated it ends 0.053 m off.
    On held-out seeds (10-19, 560 paired episodes over the 10 scenarios, `to` under nominal,
    estimation, latency, actuator and hardware, `relaxed` under nominal and hardware) it rescued
    one episode (Stairs `relaxed` · hardware, seed 12), lost none, and left every nominal,
    estimation and latency episode equal to the bit (session 26, exploratory)."""
    from controllers.expert import ExpertPolicy
    from controllers.mpc import MpcConfig
    from controllers.wbc import WbcConfig

    return ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), wbc_config=WbcConfig(delay_min_s=0.0075))


def _learned_reference(env):
    from baselines.learned_reference import LearnedReferencePolicy

    return LearnedReferencePolicy(env)


def _expert_pd(env):
    from baselines.imitation.teacher import PdTeacher

    return PdTeacher(env)


def _bc(env):
    from baselines.imitation.bc import shipped_policy

    return shipped_policy(env, "bc")


def _dagger(env):
    from baselines.imitation.bc import shipped_policy

    return shipped_policy(env, "dagger")


def _imitation_supports(kind: str):
    def supports(scenario: str) -> bool:
        from baselines.imitation.bc import shipped_scenarios

        return scenario in shipped_scenarios(kind)

    return supports


def _ppo(env):
    from baselines.rl.ppo import shipped_policy

    return shipped_policy(env)


def _ppo_supports(scenario: str) -> bool:
    from baselines.rl.ppo import shipped_scenarios

    return scenario in shipped_scenarios()


def _learned_reference_supports(scenario: str) -> bool:
    from baselines.learned_reference import supports

    return supports(parse_scenario(scenario))


CONTROLLERS: dict[str, Callable] = {
    "expert": _expert,
    "expert_wheels": _expert_wheels,
    "wbc_only": _wbc_only,
    "learned_reference": _learned_reference,
    "expert_pd": _expert_pd,
    "bc": _bc,
    "dagger": _dagger,
    "ppo": _ppo,
}
"""Built-in controllers, in the tables' order."""

SUPPORTS: dict[str, Callable[[str], bool]] = {
    "learned_reference": _learned_reference_supports,
    "bc": _imitation_supports("bc"),
    "dagger": _imitation_supports("dagger"),
    "ppo": _ppo_supports,
}
"""Controllers that cover only some scenarios (the others are not run and show "—")."""

ACTION_MODES: dict[str, str] = {"expert_pd": "pd", "bc": "pd", "dagger": "pd", "ppo": "pd"}
"""Controllers that act in another action mode than the env's default ``"torque"``."""

REFERENCE_QUALITIES: dict[str, tuple[str, ...]] = {
    "learned_reference": ("to",),
    "bc": ("to",),
    "dagger": ("to",),
    "ppo": ("to",),
}
"""Controllers that run on some reference qualities only: the learned reference tracks its own
network's plan, so it is scored against the TO reference it imitates, and nothing else; the
learned policies were trained on the TO references' episodes (their observation previews them)."""

BASELINE = "wbc_only"
"""The controller every other one is compared with, paired by seed (the thesis's WBC without MPC)."""

_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


def split_spec(spec: str) -> tuple[str, str]:
    """``(name, target)`` of a controller spec; the target is a built-in name or ``module:attr``."""
    spec = spec.strip()
    name, _, target = spec.rpartition("=") if "=" in spec else ("", "", spec)
    if not target:
        raise ConfigError(f"empty controller spec {spec!r}; expected a built-in name or module.path:factory")
    if ":" in target:
        module, _, attr = target.partition(":")
        if not module or not attr:
            raise ConfigError(f"controller spec {spec!r} must read module.path:factory")
        name = name or attr.rsplit(".", 1)[-1]
    else:
        if target not in CONTROLLERS:
            raise UnknownNameError("controller", target, [*CONTROLLERS, "module.path:factory"])
        name = name or target
    if not _NAME.match(name):
        raise ConfigError(f"controller name {name!r} may hold only letters, digits, '_', '.', '-'")
    return name, target


def resolve(target: str) -> Callable:
    """The factory a spec's target names (imports ``module`` for ``module:attr``)."""
    if ":" not in target:
        return CONTROLLERS[target]
    module, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(module)
    except ImportError as e:
        raise ConfigError(f"cannot import controller module {module!r}: {e}") from e
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"module {module!r} has no attribute {attr!r} (controller {target!r})")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"controller {target!r} is not callable; expected a factory env -> policy")
    return obj


def spec_of(factory: Callable) -> str:
    """The ``module:qualname`` spec of a module-level factory, checked to resolve back to it (so
    worker processes can import it)."""
    module, qualname = getattr(factory, "__module__", None), getattr(factory, "__qualname__", "")
    if module is None or "<" in qualname or module == "__main__":
        raise ConfigError(
            f"controller factory {factory!r} must be a module-level function or class of an importable "
            "module (not a lambda, a closure or a __main__ function) so that worker processes can import it"
        )
    target = f"{module}:{qualname}"
    if resolve(target) is not factory:
        raise ConfigError(f"{target} does not resolve back to {factory!r}")
    return target


def action_mode(target: str) -> str:
    """The env action mode the controller acts in (user controllers: ``"torque"``)."""
    return ACTION_MODES.get(target, "torque")


def supports(target: str, scenario: str, reference: str) -> bool:
    """Whether the controller runs on `scenario` with `reference` (user controllers run everywhere)."""
    if reference not in REFERENCE_QUALITIES.get(target, (reference,)):
        return False
    return target not in SUPPORTS or SUPPORTS[target](scenario)


def check_policy(policy, target: str) -> None:
    """Raise `ConfigError` when `policy` lacks the ``predict``/``reset`` contract."""
    missing = [m for m in ("predict", "reset") if not callable(getattr(policy, m, None))]
    if missing:
        raise ConfigError(
            f"controller {target!r} returned {type(policy).__name__}, which lacks {', '.join(missing)}(); "
            "a policy needs predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state) "
            "and reset()"
        )
