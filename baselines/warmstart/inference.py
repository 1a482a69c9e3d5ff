"""The learned warm start without torch: a checkpoint read with numpy, its MLP evaluated in numpy.

The planner starts IPOPT from it (`planners.to.solver.plan_with_fallback`), where importing torch
would cost more than the iterations it saves (2-3.5 s on this machine, against ~0.1 s per IPOPT
iteration of a trot); training stays in torch (`baselines.warmstart.model`). The forward pass is
three matrix products and two tanh: written here rather than pulling a second framework.

A checkpoint (``<family>.npz``) holds the network's weights (``net/<name>``, torch's state-dict
names), the normalization and PCA statistics and the multiplier memory (``stats/<name>``), and its
metadata as JSON (``meta``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from baselines.warmstart.families import family

K_MULTIPLIERS = 3  # training samples whose multipliers are interpolated
CHECKPOINTS = Path(__file__).parent / "checkpoints"
SUFFIX = ".npz"


def shipped_checkpoint(family_name: str) -> Path:
    """The small trained checkpoint shipped with the package for `family_name`."""
    return CHECKPOINTS / f"{family_name}{SUFFIX}"


def read_checkpoint(path: str | Path) -> dict:
    """{"stats": {...}, "net": {name: array}, "meta": {...}} of a checkpoint file."""
    with np.load(Path(path), allow_pickle=False) as z:
        out = {"stats": {}, "net": {}, "meta": json.loads(str(z["meta"]))}
        for key in z.files:
            kind, _, name = key.partition("/")
            if kind in ("stats", "net"):
                out[kind][name] = z[key]
    return out


PREDICTORS = ("mlp", "nearest")
"""What a checkpoint predicts the decision vector with (its ``meta["predictor"]``): ``mlp``, the
network (multipliers from the memory's `K_MULTIPLIERS` nearest samples); ``nearest``, the memory
of motion itself: the nearest training sample's solution and its own multipliers, a consistent
primal-dual pair. The network averages solutions, which is right where they vary smoothly with
the goal (the flat families) and wrong where nearby goals end in different optima (the slope
family: on the registered Slope 68 IPOPT iterations from the network's guess, 7 from the nearest
sample's, 50 from the heuristic; on its 5 validation members 13 / 15 median, 20 / 12.4 mean and
38 / 20 at worst, `results/warmstart_selection_slope.json`, `benchmarks/warmstart_selection.py`).
The slope_trot and rough checkpoints use it on the slope's evidence: their 1 and 3 validation
members are too few to choose by. The pinned-schedule families use the network, each on its 4
validation members (`results/warmstart_selection_{gap,stairs}.json`): gap, network against
memory, 37.5 / failed median, 45 / - mean, 91 / failed worst (the memory failed 2 of 4: its
nearest member ends in another optimum); stairs 3 / 3 median, 3.25 / 3.25 mean (a tie, the
network's validation loss 0.005 against 0.07)."""


class LearnedStart:
    """A trained warm-start model's predictions, in numpy (see the module docstring).

    `stats`: p_mean, p_std, w_mean, w_std, basis (k, nw; empty for the direct MLP), c_std (k,),
    memory_params (n, 3), memory_lam (n, ng + nw), and for the ``nearest`` predictor memory_w
    (n, nw), the training solutions. `layers`: the MLP's [(weight, bias), ...]."""

    def __init__(self, family_name: str, stats: dict, meta: dict, layers: list[tuple[np.ndarray, np.ndarray]]):
        self.family = family(family_name)
        self.stats = stats
        self.meta = meta
        self.layers = layers

    @property
    def predictor(self) -> str:
        return self.meta.get("predictor", "mlp")

    def _nearest(self, params: np.ndarray) -> np.ndarray:
        """The memory's samples by distance to each of `params` (n, 3), in standardized
        parameters: (n, memory size) indices, nearest first."""
        s = self.stats
        d = np.linalg.norm((s["memory_params"][None] - np.atleast_2d(params)[:, None]) / s["p_std"], axis=2)
        return np.argsort(d, axis=1, kind="stable")

    @classmethod
    def load(cls, path: str | Path) -> LearnedStart:
        ckpt = read_checkpoint(path)
        names = sorted({k.rsplit(".", 1)[0] for k in ckpt["net"]}, key=lambda n: int(n.rsplit(".", 1)[-1]))
        layers = [(ckpt["net"][f"{n}.weight"].astype(float), ckpt["net"][f"{n}.bias"].astype(float)) for n in names]
        return cls(ckpt["meta"]["family"], ckpt["stats"], ckpt["meta"], layers)

    def _coefficients(self, x: np.ndarray) -> np.ndarray:
        """The network's output for standardized parameters `x` (n, 3)."""
        for k, (weight, bias) in enumerate(self.layers):
            x = x @ weight.T + bias
            if k + 1 < len(self.layers):
                x = np.tanh(x)
        return x

    def _decode(self, coeff: np.ndarray) -> np.ndarray:
        s = self.stats
        z = coeff * s["c_std"]
        return (z @ s["basis"] if len(s["basis"]) else z) * s["w_std"] + s["w_mean"]

    def predict_batch(self, params: np.ndarray) -> np.ndarray:
        s = self.stats
        if self.predictor == "nearest":
            return s["memory_w"][self._nearest(params)[:, 0]].astype(float)
        return self._decode(self._coefficients((np.atleast_2d(params) - s["p_mean"]) / s["p_std"]))

    def predict(self, params: np.ndarray, margin: float = 0.1) -> np.ndarray | None:
        """The decision vector for `params`, or None when they lie outside the family's ranges
        (widened by `margin` of their span) or the output is not finite."""
        params = np.asarray(params, float)
        if params.shape != (len(self.family.ranges),) or not np.all(np.isfinite(params)):
            return None
        if not self.family.in_range(params, margin):
            return None
        w = self.predict_batch(params)[0]
        return w if np.all(np.isfinite(w)) else None

    def multipliers(self, params: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lam_g, lam_x) for `params`: the memory's `k` nearest training samples (standardized
        parameters), inverse-distance weighted; `k` defaults to `K_MULTIPLIERS` for the ``mlp``
        predictor and 1 for ``nearest`` (the sample's own multipliers)."""
        s = self.stats
        k = k if k is not None else (1 if self.predictor == "nearest" else K_MULTIPLIERS)
        d = np.linalg.norm((s["memory_params"] - np.asarray(params, float)) / s["p_std"], axis=1)
        near = np.argsort(d, kind="stable")[:k]
        weight = 1.0 / (d[near] + 1e-9)
        lam = (weight / weight.sum()) @ s["memory_lam"][near].astype(float)
        ng = lam.size - s["w_mean"].size
        return lam[:ng], lam[ng:]

    def predict_warm_start(self, params: np.ndarray, margin: float = 0.1):
        """(w, lam_g, lam_x) for `params`: the network's decision vector and the memory's
        multipliers, for IPOPT's primal-dual warm start (`plan(..., multipliers=)`); None as in
        `predict`."""
        w = self.predict(params, margin)
        return None if w is None else (w, *self.multipliers(params))


def learned_start(scenario, robot, config, model) -> tuple[str, tuple, object] | None:
    """(family name, (w, lam_g, lam_x), schedule) of the shipped checkpoint whose family contains
    `scenario`, for the default robot, TO configuration and control model; None where none does
    (or the prediction falls back, `LearnedStart.predict`). `schedule` is the contact schedule the
    start is laid out on (`Family.schedule`: the base's for a pinned family, else None, the
    scenario's own). A checkpoint that no longer fits the NLP is refused by `plan` (`ConfigError`;
    `plan_with_fallback` then starts from the heuristic)."""
    from baselines.warmstart.families import FAMILIES
    from planners.to.formulation import TOConfig
    from wl_envs.robot.control_model import ControlModel
    from wl_envs.robot.params import default_robot_params

    if robot != default_robot_params() or config != TOConfig():
        return None
    if model is not None and model != ControlModel(robot, scenario.terrain.friction):
        return None
    for name, fam in FAMILIES.items():
        path = shipped_checkpoint(name)
        if fam.contains(scenario) and path.exists():
            start = LearnedStart.load(path).predict_warm_start(fam.params_of(scenario))
            return None if start is None else (name, start, fam.schedule(robot))
    return None
