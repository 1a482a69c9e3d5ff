"""The one-rotation paths of `wl_envs.rotations` (Python floats, taken at every control tick)
and `controllers.qp_terms.cross3` give the batched code's and numpy's numbers to the bit, so the
controllers that use them compute what they did with the batched forms."""

from __future__ import annotations

import numpy as np

from controllers.qp_terms import cross3
from wl_envs.rotations import euler_to_matrix, matrix_to_euler, quat_to_matrix


def test_one_rotation_equals_the_batched_rotation_to_the_bit():
    rng = np.random.default_rng(0)
    euler = rng.uniform(-np.pi, np.pi, (200, 3))
    euler[:, 1] /= 2  # pitch in (-pi/2, pi/2)
    quat = rng.normal(size=(200, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    R_batch = euler_to_matrix(euler)
    Q_batch = quat_to_matrix(quat)
    E_batch = matrix_to_euler(R_batch)
    for k in range(len(euler)):
        assert np.array_equal(euler_to_matrix(euler[k]), R_batch[k])
        assert np.array_equal(quat_to_matrix(quat[k]), Q_batch[k])
        assert np.array_equal(matrix_to_euler(R_batch[k]), E_batch[k])
    np.testing.assert_allclose(E_batch, euler, atol=1e-12)  # and they are inverses


def test_cross3_is_np_cross_to_the_bit_along_any_axis():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    assert np.array_equal(cross3(a, b), np.cross(a, b))
    assert np.array_equal(cross3(a[0], b[0]), np.cross(a[0], b[0]))
    assert np.array_equal(cross3(a[0], b), np.cross(a[0], b))  # broadcast
    # along axis 1 of (n, 3, m): each column of m crossed with the row vector of its stack
    r, J = rng.normal(size=(4, 3)), rng.normal(size=(4, 3, 22))
    expected = np.cross(r[:, None, :], J.transpose(0, 2, 1)).transpose(0, 2, 1)
    assert np.array_equal(cross3(r[:, :, None], J, axis=1), expected)
