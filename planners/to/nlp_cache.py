"""The TO's built NLPs kept on disk, so that a new process solves without building.

Building an NLP is most of a cold `wl-plan`: the Python expression graph (3-4 s on TrotForward)
and its assembly (`planners.to.assembly`: 3-4 s). Everything IPOPT and `plan` need afterwards is
numbers and casadi Functions: the bounds, the start, the layout, the sampler
(`NlpFormulation.evaluate`), the assembly's constant maps and its small graphs. `load_or_build`
stores them (one pickle per structure, written atomically) and, in a later process, loads them as
a `CachedNlp` in about a second.

The key (`nlp_key`) hashes everything the NLP's structure is built from: the scenario without its
goal (terrain included), the robot, the TO configuration, the control model, the contact schedule,
`wl_envs.reference.planner_code_version` (so editing the planner invalidates every entry) and
casadi's version. The goal and the initial guess's values enter the NLP only through its start
point and bounds, recomputed for each plan (`NlpFormulation.initial_point`, milliseconds), so one
entry serves every goal of a structure (a warm-start family, `baselines.warmstart.families`).

The folder is ``<cache>/nlp`` beside the on-demand references (`wl_envs.reference.cache_root`);
``WL_ENVS_NLP_CACHE=0`` turns the cache off. Entries are 25-75 MB; the least recently used beyond
`MAX_BYTES` in all are deleted.

A `CachedNlp` answers what `plan` and the feasibility check ask of an NLP; anything else
(`NlpFormulation.row_times` for a re-plan, the expression graph) builds the full `NlpFormulation`
on first use, from the same inputs, and is answered by it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import pickle
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from planners.to.assembly import AssembledNlp
from planners.to.formulation import NlpFormulation, TOConfig, bounds_for_goal
from planners.to.variables import Block, VariableLayout
from wl_envs.reference import cache_root, planner_code_version

log = logging.getLogger("planners.to")

CACHE_ENV = "WL_ENVS_NLP_CACHE"
MAX_BYTES = 2 * 1024**3
"""The cache's size budget [bytes]. Entries measured (session 25): 49 MB for TrotForward, 42 MB for
the Gap and the Stairs, 54 MB for SlopeTrot, 71 MB for Rough (498 MB while its contact rows held
the heightfield's smoothed height function inline, each row its own copy)."""
FORMAT = 1


def nlp_cache_dir() -> Path:
    """``<cache>/nlp`` (`wl_envs.reference.cache_root`)."""
    return cache_root() / "nlp"


def enabled() -> bool:
    return os.environ.get(CACHE_ENV, "1") not in ("0", "false", "no", "off")


def _digest_guess(guess) -> str:
    """A hash of an initial guess's numbers (`planners.to.initialization.TrajectoryGuess`)."""
    digest = hashlib.sha256()
    trajectory = guess.traj
    for name in ("t", "base_pos", "base_vel", "base_euler", "base_euler_rate", "wheel_pos", "wheel_vel",
                 "wheel_force", "contact"):  # fmt: skip
        digest.update(np.ascontiguousarray(getattr(trajectory, name), float).tobytes())
    digest.update(repr((guess.schedule, float(guess.mass))).encode())
    return digest.hexdigest()


def nlp_key(scenario, robot, schedule, guess, config: TOConfig, model) -> str:
    """The content address of the NLP's structure built from these inputs (see the module
    docstring): the goal and the guess's values enter only the start point and the bounds
    (`NlpFormulation.initial_point`), so they are not part of it -- except with lifted base
    states, whose starts follow from the rows."""
    exact = config.lift_base_states
    skip = {"description", "nominal_speed"} | (set() if exact else {"goal_xy", "goal_yaw"})
    content = {
        "scenario": {
            f.name: (scenario.terrain.describe() if f.name == "terrain" else getattr(scenario, f.name))
            for f in dataclasses.fields(scenario)
            if f.name not in skip
        },
        "robot": dataclasses.asdict(robot),
        "config": {"class": type(config).__name__, **dataclasses.asdict(config)},
        "model": repr(model),
        "schedule": repr(schedule),
        "guess": _digest_guess(guess) if exact else None,
        "code": planner_code_version(),
        "casadi": ca.__version__,
        "format": FORMAT,
    }
    text = json.dumps(content, sort_keys=True, default=repr)
    return f"{scenario.name}-{hashlib.sha256(text.encode()).hexdigest()[:24]}"


class _Layout:
    """A cached NLP's `VariableLayout`: its blocks without their symbols."""

    def __init__(self, blocks: list[Block]):
        self.blocks = {b.name: b for b in blocks}
        self.size = sum(b.size for b in blocks)

    describe = VariableLayout.describe


# what a CachedNlp keeps of an NlpFormulation (the rest is built on demand)
_ARRAYS = ("w0", "lbw", "ubw", "lbg", "ubg", "inertia", "com_B")
_VALUES = ("T", "mass", "mu", "base_dt", "wheels", "graph_hash", "g_families", "goal_indices")


class CachedNlp:
    """An NLP loaded from the cache (see the module docstring): `plan`'s view of an
    `NlpFormulation`, with the full formulation built on first use of anything else."""

    recorded = True

    def __init__(self, inputs: tuple, state: dict, assembled: AssembledNlp):
        self._inputs = inputs  # (scenario, robot, schedule, guess, config, model)
        self._full: NlpFormulation | None = None
        self.scenario, self.robot, self.schedule, _, self.config, self.model = inputs
        self.terrain = self.scenario.terrain
        for name in (*_ARRAYS, *_VALUES):
            setattr(self, name, state[name])
        if not self.config.lift_base_states:  # this goal's and guess's (the entry's may be another member's)
            self.w0, self.lbw, self.ubw = NlpFormulation.initial_point(*inputs)
        self.layout = _Layout(state["layout"])
        self.evaluate = state["evaluate"]
        self._assembled = assembled

    def assembled(self) -> AssembledNlp:
        return self._assembled

    def bounds_for_goal(self, goal_pos, goal_euler) -> tuple[np.ndarray, np.ndarray]:
        """`NlpFormulation.bounds_for_goal`."""
        return bounds_for_goal(self.lbw, self.ubw, self.goal_indices, goal_pos, goal_euler)

    def formulation(self) -> NlpFormulation:
        """The full `NlpFormulation` (built on first call, ~4 s for a trot)."""
        if self._full is None:
            t0 = time.perf_counter()
            scenario, robot, schedule, guess, config, model = self._inputs
            self._full = NlpFormulation(scenario, robot, schedule, guess, config, model=model, record_kernels=True)
            log.info("built the full NLP of %s behind its cached form in %.1f s", scenario.name,
                     time.perf_counter() - t0)  # fmt: skip
        return self._full

    def __getattr__(self, name: str):
        # only for attributes not set in __init__: the full formulation's
        if name.startswith("__") or name in ("_full", "_inputs"):
            raise AttributeError(name)
        return getattr(self.formulation(), name)


def _state(nlp: NlpFormulation) -> dict:
    state = {name: np.asarray(getattr(nlp, name), float) for name in _ARRAYS}
    state.update({name: getattr(nlp, name) for name in _VALUES})
    state["layout"] = [dataclasses.replace(b, symbol=None) for b in nlp.layout.blocks.values()]
    state["evaluate"] = nlp.evaluate
    state["assembled"] = nlp.assembled().state()
    return state


def _prune(folder: Path) -> None:
    """Delete the least recently used entries beyond `MAX_BYTES` in all (the newest is kept)."""
    entries = sorted(folder.glob("*.pkl"), key=lambda p: p.stat().st_mtime, reverse=True)
    total = 0
    for k, entry in enumerate(entries):
        total += entry.stat().st_size
        if k and total > MAX_BYTES:
            entry.unlink(missing_ok=True)


def load_or_build(scenario, robot, schedule, guess, config: TOConfig, model, compiled: bool = True):
    """The NLP of these inputs with its IPOPT functions ready (`AssembledNlp.functions`): loaded
    from the cache as a `CachedNlp`, or built (an `NlpFormulation`, recorded) and stored. A
    config without kernel calls is built and not stored (`plan` solves it unassembled)."""
    inputs = (scenario, robot, schedule, guess, config, model)
    path = nlp_cache_dir() / f"{nlp_key(*inputs)}.pkl" if enabled() else None
    if path is not None and path.exists():
        t0 = time.perf_counter()
        try:
            with open(path, "rb") as f:
                state = pickle.load(f)
            assembled = AssembledNlp.from_state(state["assembled"])
            assembled.functions(compiled)
            nlp = CachedNlp(inputs, state, assembled)
        except Exception as e:  # a damaged or foreign entry: rebuilt below
            log.warning("the cached NLP %s could not be loaded (%s); building it", path.name, e)
        else:
            os.utime(path)
            log.info("loaded the NLP of %s from %s in %.2f s", scenario.name, path, time.perf_counter() - t0)
            return nlp
    nlp = NlpFormulation(scenario, robot, schedule, guess, config, model=model, record_kernels=True)
    if not nlp.recorded:
        return nlp
    nlp.assembled().functions(compiled)
    if path is not None:
        _store(path, _state(nlp))
    return nlp


def _store(path: Path, state: dict) -> None:
    """Write an entry atomically (a concurrent process sees it whole or not at all); a full or
    read-only disk costs the entry, with a warning, not the plan."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
        tmp = None
        _prune(path.parent)
    except OSError as e:
        log.warning("the NLP could not be stored in %s (%s); it will be built again next time", path.parent, e)
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
