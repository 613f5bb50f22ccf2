"""The tick's 3-vector helpers against numpy's own (they are written out for speed)."""

import math

import numpy as np
import pytest

from vf_drake.geometry import angle_between, clip_norm, cross3, norm3, perpendicular_basis


def _directions(count=500, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((count, 3))
    d[: count // 5, rng.integers(3)] = 0.0  # in a coordinate plane
    axes = np.vstack((np.eye(3), -np.eye(3), [[1, 1, 0], [1, 1, 1], [0, -1, 1]]))
    d = np.vstack((axes, d))  # ties in |d_i| choose the first axis, as np.argmin would
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_cross3_is_the_cross_product_for_arrays_and_sequences():
    rng = np.random.default_rng(1)
    for a, b in rng.standard_normal((100, 2, 3)):
        np.testing.assert_allclose(cross3(a, b), np.cross(a, b), atol=1e-15)
    assert cross3((1.0, 0.0, 0.0), [0.0, 1.0, 0.0]).tolist() == [0.0, 0.0, 1.0]


def test_perpendicular_basis_is_orthonormal_right_handed_and_deterministic():
    for d in _directions():
        _check_basis(d)


def _check_basis(d):
    B = perpendicular_basis(d)
    assert B.shape == (3, 2)
    np.testing.assert_allclose(B.T @ B, np.eye(2), atol=1e-15)
    np.testing.assert_allclose(d @ B, 0.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(d, B[:, 0]), B[:, 1], atol=1e-15)
    # Seeded by the world axis least aligned with d (the first such axis on a tie).
    k = int(np.argmin(np.abs(d)))
    seed = np.eye(3)[k] - d * d[k]
    np.testing.assert_allclose(B[:, 0], seed / np.linalg.norm(seed), atol=1e-15)
    np.testing.assert_array_equal(perpendicular_basis(d.copy()), B)


def test_norms_clips_and_angles():
    v = np.array([3.0, 4.0, 12.0])
    assert norm3(v) == 13.0
    np.testing.assert_allclose(clip_norm(v, 6.5), v / 2)
    assert clip_norm(v, 20.0) is v
    a = np.array([1.0, 0.0, 0.0])
    assert angle_between(a, np.array([0.0, 1.0, 0.0])) == pytest.approx(math.pi / 2)
    tiny = np.array([math.cos(1e-9), math.sin(1e-9), 0.0])
    assert angle_between(a, tiny) == pytest.approx(1e-9, rel=1e-6)
