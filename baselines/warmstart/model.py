"""The warm-start model: scenario parameters -> TO decision vector and multipliers.

The decision vector: an MLP (2 x 128 tanh) maps the standardized parameters to every entry of
the standardized decision vector (``n_components=0``, the default); with ``n_components=k`` it
maps them to the first k principal directions of the training set's standardized solutions
(PCA by SVD) and the full vector is rebuilt from those.

The multipliers (IPOPT's primal-dual warm start needs them: from a primal guess alone IPOPT
re-centres and gains little, `benchmarks/warmstart_limits.py`): interpolated between the
`K_MULTIPLIERS` training samples nearest in standardized parameters, inverse-distance weighted,
from a memory of the training set's multipliers kept in the checkpoint.

Chosen by measurement on the validation split (`benchmarks/warmstart_selection.py`,
`results/warmstart_selection_*.json`; 10 members per family, 80 training solves, median IPOPT
iterations, drive / trot): heuristic 31 / 23.5; this model 10 / 5.5; the same decision vector with
the nearest sample's multipliers only 12 / 6; PCA-8 instead of the direct MLP 9 / 8.5 (over both
families 20 members: direct 7.5 median, 7.7 mean, 17 worst; PCA-8 8.5, 9.7, 22 -- the PCA-8 model
was the choice before the lift-off nodes entered the TO's `wheel_offset` cost); the nearest
sample's own decision vector and multipliers 13.5 / 7.5, moved to first order along its
derivatives (`tangent`) 11.5 / 7; the decision vector alone 17.5 / 13; this model trained on 160
drive solves instead of 80: 9.5 (`--dense`). Exploratory, not kept (not
in results/): a Sobolev loss on the stored derivatives (weight 0.1 / 1) gave 9 / 11.5 median
iterations on the drive members against 10 for this model; IPOPT's mu_init 1e-5 or 1e-3 gave the
same iterations as 1e-4, the monotone barrier update and bound pushes of 1e-4 more.
Validation loss of the decision vector (standardized MSE): 0.118 drive / 0.102 trot direct,
0.148 / 0.088 with PCA-8 (those figures: an earlier NLP with fewer rows). The shipped checkpoints
are trained on 160 solves per family of today's NLP (`wl-warmstart train` on `generate --n 200`):
validation loss 0.052 / 0.068 (8 PCA components: 0.068 / 0.175); on the 40 test members, 22 -> 7
median IPOPT iterations (`results/warmstart_eval*.csv`).

The checkpoint (`save` / `load`, an ``.npz`` that `baselines.warmstart.inference` reads without
torch) holds the weights, the normalization statistics, the PCA basis (none for the direct MLP),
the multiplier memory (float32) and metadata (family, parameter ranges, layout size, number of
constraints, dataset size, validation loss, versions); 4.3-4.4 MB per family (160 samples).
`WarmStartModel.predict` returns None for non-finite output or parameters outside the family's
ranges (out of distribution): callers fall back to the heuristic initialization, flagged.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from baselines.warmstart.dataset import Dataset
from baselines.warmstart.inference import (
    K_MULTIPLIERS,
    PREDICTORS,
    LearnedStart,
    read_checkpoint,
    shipped_checkpoint,
)
from wl_envs.errors import UnknownNameError
from wl_envs.files import atomic_savez

__all__ = ["K_MULTIPLIERS", "WarmStartModel", "shipped_checkpoint"]


class _Mlp(nn.Module):
    def __init__(self, n_in: int, n_out: int, hidden: int = 64, layers: int = 2):
        super().__init__()
        dims = [n_in] + [hidden] * layers
        blocks: list[nn.Module] = []
        for a, b in itertools.pairwise(dims):
            blocks += [nn.Linear(a, b), nn.Tanh()]
        blocks.append(nn.Linear(dims[-1], n_out))
        self.net = nn.Sequential(*blocks)

    def forward(self, x):
        return self.net(x)


class WarmStartModel(LearnedStart):
    """PCA + MLP (see the module docstring). Build with `fit`, or `load` a checkpoint. Its
    predictions are `LearnedStart`'s, the network evaluated by torch."""

    def __init__(self, family_name: str, stats: dict, net: _Mlp, meta: dict):
        super().__init__(family_name, stats, meta, layers=[])
        self.net = net

    # -- training ------------------------------------------------------------------------------
    @classmethod
    def fit(
        cls,
        train: Dataset,
        val: Dataset,
        n_components: int = 0,
        epochs: int = 3000,
        lr: float = 3e-3,
        hidden: int = 128,
        weight_decay: float = 1e-4,
        seed: int = 0,
        predictor: str = "mlp",
    ) -> tuple[WarmStartModel, dict]:
        """Train on `train`, report the loss on `val` (mean squared error of the standardized
        decision vector) at initialization and after training. ``n_components=0`` trains the
        direct MLP (no PCA, the default). `predictor` (`inference.PREDICTORS`): ``nearest`` also
        keeps the training solutions and predicts with them (the network is trained all the
        same, its loss in the history). Returns (model, history)."""
        if predictor not in PREDICTORS:
            raise UnknownNameError("predictor", predictor, PREDICTORS)
        torch.manual_seed(seed)
        P, W = train.params, train.w
        p_mean, p_std = P.mean(0), P.std(0) + 1e-9
        w_mean, w_std = W.mean(0), W.std(0) + 1e-6
        Z = (W - w_mean) / w_std
        if n_components > 0:
            _, _, vt = np.linalg.svd(Z, full_matrices=False)
            k = min(n_components, len(P) - 1, vt.shape[0])
            basis = vt[:k]
        else:  # the direct MLP: every entry of the standardized decision vector (no basis stored)
            k, basis = Z.shape[1], np.zeros((0, Z.shape[1]))
        C = Z @ basis.T if len(basis) else Z
        c_std = C.std(0) + 1e-9
        stats = {"p_mean": p_mean, "p_std": p_std, "w_mean": w_mean, "w_std": w_std, "basis": basis, "c_std": c_std}
        # the multiplier memory: the training samples' parameters and multipliers [lam_g, lam_x]
        stats["memory_params"] = P.copy()
        stats["memory_lam"] = np.concatenate([train.lam_g, train.lam_x], axis=1).astype(np.float32)
        if predictor == "nearest":
            stats["memory_w"] = W.copy()
        net = _Mlp(P.shape[1], k, hidden)
        model = cls(train.family, stats, net, {})
        x = torch.tensor((P - p_mean) / p_std, dtype=torch.float32)
        y = torch.tensor(C / c_std, dtype=torch.float32)
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
        history = {"val_loss_init": model.val_loss(val), "train_loss": []}
        t0 = time.perf_counter()
        for epoch in range(epochs):
            opt.zero_grad()
            loss = ((net(x) - y) ** 2).mean()
            loss.backward()
            opt.step()
            if epoch % 100 == 0 or epoch == epochs - 1:
                history["train_loss"].append((epoch, loss.item()))
        history["val_loss"] = model.val_loss(val)
        model.meta = {"predictor": predictor}
        history["predictor_val_loss"] = model.val_loss(val)
        history["pca_floor_val_loss"] = model.val_loss(val, pca_only=True)
        history["train_time_s"] = time.perf_counter() - t0
        model.meta = {
            "family": train.family,
            "ranges": [list(r) for r in model.family.ranges],
            "n_train": len(train),
            "n_val": len(val),
            "n_components": k,
            "hidden": hidden,
            "layout_size": int(W.shape[1]),
            "n_constraints": int(train.lam_g.shape[1]),
            "predictor": predictor,
            "val_loss": history["val_loss"],
            "predictor_val_loss": history["predictor_val_loss"],
            "val_loss_init": history["val_loss_init"],
            "torch": torch.__version__,
            "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        return model, history

    # -- use ------------------------------------------------------------------------------------
    def _coefficients(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.net(torch.tensor(x, dtype=torch.float32)).numpy().astype(float)

    def val_loss(self, val: Dataset, pca_only: bool = False) -> float:
        """Mean squared error of the standardized decision vector on `val` (with `pca_only`: of
        the best reconstruction in the PCA basis, the floor of this model's loss)."""
        if len(val) == 0:
            return float("nan")
        s = self.stats
        if pca_only:
            if not len(s["basis"]):
                return 0.0  # the direct MLP: no projection
            Z = (val.w - s["w_mean"]) / s["w_std"]
            pred = (Z @ s["basis"].T) @ s["basis"] * s["w_std"] + s["w_mean"]
        else:
            pred = self.predict_batch(val.params)
        return float(np.mean(((pred - val.w) / s["w_std"]) ** 2))

    # -- checkpoints ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """The checkpoint as `baselines.warmstart.inference` reads it (``.npz``: weights, statistics,
        metadata), written atomically."""
        arrays = {f"stats/{k}": np.asarray(v) for k, v in self.stats.items()}
        arrays.update({f"net/{k}": v.detach().numpy() for k, v in self.net.state_dict().items()})
        meta = {
            **self.meta,
            "family": self.family.name,
            "n_in": int(self.stats["p_mean"].shape[0]),
            "n_out": int(len(self.stats["basis"]) or self.stats["w_mean"].size),
            "hidden": int(self.meta.get("hidden", 64)),
        }
        return atomic_savez(Path(path), meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> WarmStartModel:
        ckpt = read_checkpoint(path)
        meta = ckpt["meta"]
        net = _Mlp(meta["n_in"], meta["n_out"], meta["hidden"])
        net.load_state_dict({k: torch.from_numpy(v) for k, v in ckpt["net"].items()})
        net.eval()
        return cls(meta["family"], ckpt["stats"], net, meta)
