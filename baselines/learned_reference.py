"""The learned reference without a solve ("trajectory relaxation", thesis §4.2): the warm-start
network's trajectory for the env's scenario, handed straight to the expert's MPC + WBC as the
reference they track. The episode is still scored against the env's (TO) reference."""

from __future__ import annotations

import copy
import functools

import numpy as np

from baselines.warmstart.families import FAMILIES, family_of
from baselines.warmstart.model import WarmStartModel, shipped_checkpoint
from controllers.expert import ExpertPolicy
from controllers.policy import unwrap_env
from wl_envs.errors import ConfigError
from wl_envs.scenarios import Scenario
from wl_envs.trajectory import Trajectory


def supports(scenario: Scenario) -> bool:
    """Whether a shipped warm-start family holds `scenario`."""
    f = family_of(scenario)
    return f is not None and shipped_checkpoint(f.name).exists()


def learned_trajectory(scenario: Scenario, robot, checkpoint=None) -> Trajectory:
    """The network's decision vector for `scenario`, sampled as a Trajectory (source "learned").

    Kept per process for the shipped checkpoints (building the NLP that samples it costs seconds)."""
    if checkpoint is None:
        return copy.deepcopy(_shipped_learned_trajectory(scenario, robot))
    return _learned_trajectory(scenario, robot, checkpoint)


@functools.lru_cache(maxsize=16)
def _shipped_learned_trajectory(scenario: Scenario, robot) -> Trajectory:
    return _learned_trajectory(scenario, robot, None)


def _learned_trajectory(scenario: Scenario, robot, checkpoint) -> Trajectory:
    from planners.to.formulation import NlpFormulation, TOConfig
    from planners.to.initialization import heuristic_guess
    from planners.to.solver import to_trajectory

    fam = family_of(scenario)
    if fam is None:
        raise ConfigError(
            f"no warm-start family holds scenario {scenario.name!r} (families: "
            + ", ".join(f"{f.name} (varies {f.base})" for f in FAMILIES.values())
            + ")"
        )
    model = WarmStartModel.load(checkpoint or shipped_checkpoint(fam.name))
    w = model.predict(fam.params_of(scenario))
    if w is None:
        raise ConfigError(
            f"the {fam.name} model has no valid output for {scenario.name!r} (out of range or non-finite)"
        )
    # the NLP the family's samples solved: the scenario's own schedule, or the base's (pinned)
    guess, schedule = heuristic_guess(scenario, robot, robot.total_mass, fam.schedule(robot))
    nlp = NlpFormulation(scenario, robot, schedule, guess, TOConfig())
    w = np.clip(w, nlp.lbw, nlp.ubw)
    trajectory = to_trajectory(nlp, w, scenario, robot, robot.total_mass, {"source": "learned", "family": fam.name})
    trajectory.meta["source"] = "learned"
    return trajectory


class LearnedReferencePolicy(ExpertPolicy):
    """``LearnedReferencePolicy(env)``: the expert tracking `learned_trajectory` of the env's scenario."""

    name = "learned_reference"

    def __init__(self, env, checkpoint=None):
        base = unwrap_env(env)
        super().__init__(env, reference=learned_trajectory(base.scenario, base.robot, checkpoint))
