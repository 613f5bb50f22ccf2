"""The paper's polyhedral balls (eq. 22.8, 22.14) and their approach to the inscribed sphere."""

import itertools

import numpy as np
import pytest

from vf_drake import FixtureError
from vf_drake.polyhedra import (
    MAX_FACETS,
    circle_facets,
    circumradius,
    facets_for,
    is_bounded,
    sphere_facets,
    spread_sphere_facets,
)


def test_sphere_rows_follow_eq_22_8():
    F = sphere_facets(3, 3)
    alpha = 2 * np.pi / 3
    expected_row = [np.cos(alpha) * np.cos(alpha), np.cos(alpha) * np.sin(alpha), np.sin(alpha)]
    assert any(np.allclose(row, expected_row) for row in F)
    np.testing.assert_allclose(np.linalg.norm(F, axis=1), 1.0)
    assert len(F) == 9


def test_repeated_rows_of_even_n_are_dropped():
    # α = π/2 gives (0, 0, 1) for every β; the 4×4 polyhedron is the cube.
    F = sphere_facets(4, 4)
    assert len(F) == 6
    assert circumradius(F) == pytest.approx(np.sqrt(3))


@pytest.mark.parametrize("n, m", [(2, 8), (4, 2), (1, 5)])
def test_unbounded_polyhedra_are_refused(n, m):
    with pytest.raises(FixtureError, match="is unbounded"):
        sphere_facets(n, m)


def test_polyhedron_approaches_the_inscribed_sphere_as_facets_grow():
    sizes = [(3, 3), (5, 8), (9, 16), (17, 32), (33, 64)]
    radii = [circumradius(sphere_facets(n, m)) for n, m in sizes]
    assert all(r > 1.0 for r in radii)
    assert all(a > b for a, b in itertools.pairwise(radii)), radii
    assert radii[-1] < 1.01


def test_polygon_approaches_the_inscribed_circle():
    radii = [circumradius(circle_facets(n)) for n in (3, 4, 8, 32, 256)]
    np.testing.assert_allclose(radii, [1 / np.cos(np.pi / n) for n in (3, 4, 8, 32, 256)])


def test_circle_needs_three_facets():
    with pytest.raises(FixtureError, match="needs n ≥ 3"):
        circle_facets(2)


def test_spread_sphere_has_exactly_k_bounded_facets():
    for k in (8, 16, 32, 256):
        F = spread_sphere_facets(k)
        assert F.shape == (k, 3)
        assert is_bounded(F)
    assert circumradius(spread_sphere_facets(256)) < circumradius(spread_sphere_facets(32))


def test_facets_for_dispatches_and_validates():
    assert facets_for(2, 8).shape == (8, 2)
    assert facets_for(3, (3, 3)).shape == (9, 3)
    explicit = facets_for(2, [[2.0, 0.0], [0.0, 3.0], [-1.0, -1.0]])
    np.testing.assert_allclose(np.linalg.norm(explicit, axis=1), 1.0)
    with pytest.raises(FixtureError, match=r"takes facets = \(n, m\)"):
        facets_for(3, 8)
    with pytest.raises(FixtureError, match="takes facets = n"):
        facets_for(2, (3, 3))
    with pytest.raises(FixtureError, match="do not bound"):
        facets_for(2, [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])


@pytest.mark.parametrize("facets", [(3,), (8, 4, 2), (8, 4.5), "8x4"])
def test_a_sphere_bound_takes_exactly_two_ints(facets):
    # Not a ValueError from unpacking, or a silent int(4.5): the same one line as for an int.
    with pytest.raises(FixtureError, match=r"takes facets = \(n, m\), two ints"):
        facets_for(3, facets)


@pytest.mark.parametrize(
    "make, count",
    [
        (lambda: sphere_facets(100_000, 100_000), 10**10),  # asked numpy for 75 GiB
        (lambda: circle_facets(10**6), 10**6),
        (lambda: spread_sphere_facets(5000), 5000),
        (lambda: facets_for(2, np.tile([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]], (2000, 1))), 6000),
    ],
    ids=["sphere", "circle", "spread", "explicit"],
)
def test_more_than_max_facets_are_refused_before_they_are_made(make, count):
    with pytest.raises(FixtureError, match=rf"makes {count} facets, more than {MAX_FACETS}$"):
        make()
