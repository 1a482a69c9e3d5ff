"""The Trajectory type and its .npz + .json file format."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wl_envs.errors import TrajectoryFormatError
from wl_envs.reference import kinematic_reference
from wl_envs.scenarios import SCENARIOS
from wl_envs.trajectory import ARRAY_SHAPES, META_KEYS, Trajectory


@pytest.fixture
def reference(params):
    return kinematic_reference(SCENARIOS["TrotForward"], params)


def test_round_trip(reference, tmp_path):
    path = reference.save(tmp_path / "trot")
    assert path.exists() and path.with_suffix(".json").exists()
    loaded = Trajectory.load(tmp_path / "trot.json")
    for key in ARRAY_SHAPES:
        np.testing.assert_array_equal(getattr(loaded, key), getattr(reference, key))
    assert set(META_KEYS) <= set(loaded.meta)
    assert loaded.meta["source"] == "kinematic"


def test_sampling_interpolates(reference):
    s = reference.sample(0.03)  # halfway between the samples at 0.02 and 0.04
    np.testing.assert_allclose(s["base_pos"], 0.5 * (reference.base_pos[1] + reference.base_pos[2]))
    np.testing.assert_array_equal(s["contact"], reference.contact[1])
    np.testing.assert_allclose(reference.base_pos_at([0.03])[0], s["base_pos"])


def test_bad_arrays_are_rejected(reference):
    arrays = {k: getattr(reference, k) for k in ARRAY_SHAPES}
    with pytest.raises(TrajectoryFormatError, match="wheel_pos"):
        Trajectory(**{**arrays, "wheel_pos": arrays["wheel_pos"][:, :3]}, meta=reference.meta)
    bad = arrays["base_pos"].copy()
    bad[5, 1] = np.nan
    with pytest.raises(TrajectoryFormatError, match=r"non-finite value at index \(5, 1\)"):
        Trajectory(**{**arrays, "base_pos": bad}, meta=reference.meta)
    with pytest.raises(TrajectoryFormatError, match="50 Hz"):
        Trajectory(**{**arrays, "t": arrays["t"] * 1.5}, meta=reference.meta)
    with pytest.raises(TrajectoryFormatError, match="lacks the key"):
        Trajectory(**arrays, meta={"scenario": "x"})


def test_bad_files_are_rejected(reference, tmp_path):
    with pytest.raises(TrajectoryFormatError, match="does not exist"):
        Trajectory.load(tmp_path / "missing.npz")
    path = reference.save(tmp_path / "a")
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["format_version"] = 99
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(TrajectoryFormatError, match="format_version"):
        Trajectory.load(path)
    path.write_bytes(b"not a zip file")
    with pytest.raises(TrajectoryFormatError, match="cannot read"):
        Trajectory.load(path)
