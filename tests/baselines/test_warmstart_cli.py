"""`wl-warmstart` rejects bad arguments (exit 2, naming the argument, the value and what is
accepted) before any solve or training (issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

import baselines.warmstart.dataset
import baselines.warmstart.evaluate
from baselines.warmstart.cli import main
from tests.conftest import rejected


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    def work(*args, **kwargs):
        raise AssertionError("wl-warmstart started its work before rejecting its arguments")

    monkeypatch.setattr(baselines.warmstart.dataset, "generate", work)
    monkeypatch.setattr(baselines.warmstart.evaluate, "evaluate", work)


def _rejected(argv, capsys) -> str:
    return rejected(main, argv, capsys)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["generate", "--n", "-2"], "wl-warmstart generate: error: argument --n: must be an integer >= 1, got '-2'"),
        (["generate", "--n", "0"], "argument --n: must be an integer >= 1, got '0'"),
        (["generate", "--workers", "0"], "argument --workers: must be an integer >= 1, got '0'"),
        (["train", "--epochs", "0"], "argument --epochs: must be an integer >= 1, got '0'"),
        (["train", "--components", "-1"], "argument --components: must be an integer >= 0, got '-1'"),
        (
            ["eval", "--family", "gallop"],
            "argument --family: unknown family 'gallop'; valid families are: drive, trot, pace, walk",
        ),
        (
            ["eval", "--data", "/nonexistent"],  # was KeyError: 'family' after an empty evaluation
            "wl-warmstart eval: error: argument --data: no dataset folder '/nonexistent'; "
            "run `wl-warmstart generate --data /nonexistent` first",
        ),
        (["train", "--data", "/nonexistent"], "argument --data: no dataset folder '/nonexistent'"),
        (
            ["generate", "--data", "/proc/wl"],
            "argument --data: cannot write the dataset to '/proc/wl': cannot write in",
        ),
    ],
)
def test_bad_arguments_are_rejected_before_any_work(argv, message, capsys):
    assert message in _rejected(argv, capsys)


def _fake_sample(root, family, index):
    """A stored sample with what `dataset.load` reads (no solve)."""
    folder = root / family
    folder.mkdir(parents=True, exist_ok=True)
    z = np.zeros((2, 3))
    np.savez(folder / f"{index}.npz", success=True, params=np.zeros(3), w=np.zeros(2), lam_g=np.zeros(2),
             lam_x=np.zeros(2), iterations=5, solve_time_s=0.1, dw_dp=z, dlam_g_dp=z, dlam_x_dp=z,
             sensitivity_ok=True)  # fmt: skip


def test_eval_needs_test_samples_checkpoints_and_a_writable_out(tmp_path, capsys):
    (tmp_path / "data").mkdir()
    err = _rejected(["eval", "--family", "drive", "--data", str(tmp_path / "data")], capsys)
    assert err.endswith(
        f"argument --data: '{tmp_path}/data/drive' holds no successful test samples of family 'drive'; "
        f"run `wl-warmstart generate --family drive --data {tmp_path}/data` first"
    )
    for i in range(10):  # one of the first ten is a test sample
        _fake_sample(tmp_path / "data", "drive", i)
    argv = ["eval", "--family", "drive", "--data", str(tmp_path / "data")]
    err = _rejected([*argv, "--checkpoint", str(tmp_path / "none.npz")], capsys)
    assert err.endswith(f"argument --checkpoint: no checkpoint '{tmp_path}/none.npz' for family 'drive'")
    (tmp_path / "file").write_text("")
    err = _rejected([*argv, "--out", str(tmp_path / "file")], capsys)
    assert err.endswith(
        f"argument --out: cannot write the results to '{tmp_path}/file': {tmp_path}/file is a file, not a folder"
    )


def test_train_and_eval_never_write_into_the_package_or_results_by_default(tmp_path, monkeypatch):
    """A bare `wl-warmstart train` used to overwrite the shipped checkpoints, `eval` the committed
    results/: both now write under runs/ unless told otherwise."""
    from baselines.warmstart import model as model_module

    written = []
    monkeypatch.setattr(model_module.WarmStartModel, "fit", lambda *a, **k: (_Fake(written), _HIST))
    monkeypatch.setattr(baselines.warmstart.dataset, "load", lambda name, data: _FakeData())
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "warmstart").mkdir(parents=True)
    assert main(["train", "--family", "drive", "--epochs", "1"]) == 0
    assert written == [tmp_path / "runs" / "warmstart-checkpoints" / "drive.npz"]
    shipped = model_module.shipped_checkpoint("drive")
    assert shipped.exists() and shipped.parent != written[0].parent


_HIST = {
    "val_loss_init": 1.0,
    "val_loss": 0.5,
    "pca_floor_val_loss": 0.0,
    "predictor_val_loss": 0.5,
    "train_time_s": 0.0,
}


class _Fake:
    def __init__(self, written):
        self.written = written

    def save(self, path):
        self.written.append(path.absolute())
        return path


class _FakeData:
    def part(self, name):
        return list(range(10))


def test_eval_merges_a_family_into_the_evaluation_already_written(tmp_path):
    """`wl-warmstart eval --family F --out results` replaces F's rows and keeps the others', so
    one family is added or re-run without re-running the rest; the metadata says which day
    measured which family."""
    import json

    import pandas as pd

    from baselines.warmstart.cli import _merge

    def rows(family, iterations):
        return pd.DataFrame(
            [{"family": family, "index": i, "init": init, "iterations": it}
             for i in (0, 10) for init, it in zip(("heuristic", "learned"), iterations, strict=True)]
        )  # fmt: skip

    pd.concat([rows("drive", (24, 9)), rows("trot", (20, 7))]).to_csv(
        tmp_path / "warmstart_eval_samples.csv", index=False
    )
    old = {"families": ["drive", "trot"], "checkpoints": {"drive": "d.npz", "trot": "t.npz"},
           "dates": {"drive": "2026-12-01", "trot": "2026-12-02"}}  # fmt: skip
    (tmp_path / "warmstart_eval.json").write_text(json.dumps(old))
    merged, meta = _merge(tmp_path, pd.concat([rows("trot", (20, 5)), rows("gap", (88, 12))]),
                          {"trot": "t2.npz", "gap": "g.npz"})  # fmt: skip
    by = merged.groupby(["family", "init"])["iterations"].median()
    assert (by["drive", "learned"], by["trot", "learned"], by["gap", "learned"]) == (9, 5, 12)
    assert len(merged) == 12 and list(merged.columns) == ["family", "index", "init", "iterations"]  # trot replaced
    assert meta["families"] == ["drive", "gap", "trot"]
    assert meta["checkpoints"] == {"drive": "d.npz", "gap": "g.npz", "trot": "t2.npz"}
    assert meta["dates"]["drive"] == "2026-12-01" and meta["dates"]["gap"] == meta["dates"]["trot"] == meta["date"]
