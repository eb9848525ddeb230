"""Cell-list neighbour search against brute force and cKDTree."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pycpm.neighbours import bounds
from pycpm.neighbours import cell_order, find_neighbours


def _brute_force(points, radius):
    difference = points[:, None, :] - points[None, :, :]
    squared = np.zeros(difference.shape[:2])
    for a in range(points.shape[1]):  # Same arithmetic as the kernel
        squared += difference[..., a] * difference[..., a]
    mask = squared <= radius * radius
    np.fill_diagonal(mask, False)
    return [np.flatnonzero(row) for row in mask]


def _rows(neighbours):
    return [
        neighbours.indices[neighbours.offsets[i] : neighbours.offsets[i + 1]] for i in range(neighbours.n_particles)
    ]


@pytest.mark.parametrize("dim", [2, 3])
def test_random_points_match_brute_force(dim):
    rng = np.random.default_rng(dim)
    points = rng.uniform(-1.0, 2.0, (1500 if dim == 2 else 2500, dim))
    radius = 0.21
    found = find_neighbours(points, radius)
    expected = _brute_force(points, radius)
    for row, reference in zip(_rows(found), expected):
        np.testing.assert_array_equal(row, reference)


@pytest.mark.parametrize("dim", [2, 3])
def test_lattice_matches_kdtree(dim, lattice):
    _, points = lattice(dim, 12, 0.01, 0.0)
    radius = 0.021
    found = find_neighbours(points, radius)
    tree = cKDTree(points)
    for i, row in enumerate(_rows(found)):
        reference = sorted(set(tree.query_ball_point(points[i], radius)) - {i})
        np.testing.assert_array_equal(row, reference)
    # Interior node of a square/cubic lattice: 12 neighbours within 2.1 L0 in 2D, 32 in 3D.
    assert found.counts().max() == {2: 12, 3: 32}[dim]


@pytest.mark.parametrize("dim", [2, 3])
def test_pairs_exactly_at_radius_are_neighbours(dim):
    radius = 0.25  # A power of two: r^2 and coordinates are exact
    points = np.zeros((4, dim))
    points[1, 0] = radius  # Exactly at r_e
    points[2, 1] = -radius
    points[3, 0] = radius + 2.0**-30  # Just outside
    rows = _rows(find_neighbours(points, radius))
    np.testing.assert_array_equal(rows[0], [1, 2])
    np.testing.assert_array_equal(rows[3], [1])
    assert [list(r) for r in rows] == [list(r) for r in _brute_force(points, radius)]


def test_rows_are_sorted_and_symmetric():
    rng = np.random.default_rng(5)
    points = rng.uniform(0.0, 1.0, (3000, 2))
    found = find_neighbours(points, 0.05)
    owners = found.owner
    forward = set(zip(owners.tolist(), found.indices.tolist()))
    assert forward == {(j, i) for i, j in forward}
    for row in _rows(found):
        assert np.all(np.diff(row) > 0)


def test_cell_order_is_a_permutation_that_preserves_neighbourhoods():
    rng = np.random.default_rng(7)
    points = rng.uniform(0.0, 1.0, (2000, 3))
    order = cell_order(points, 0.1)
    assert sorted(order.tolist()) == list(range(len(points)))
    before = find_neighbours(points, 0.1)
    after = find_neighbours(points[order], 0.1)
    mapped = {tuple(sorted(order[row].tolist())) for row in _rows(after)}
    assert mapped == {tuple(row.tolist()) for row in _rows(before)}


def test_single_and_separate_particles():
    found = find_neighbours(np.array([[0.0, 0.0], [10.0, 10.0]]), 0.1)
    assert found.n_pairs == 0
    assert found.offsets.tolist() == [0, 0, 0]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_rejects_positions_that_are_not_finite(bad):
    points = np.random.default_rng(1).uniform(0.0, 1.0, (20000, 2))  # Several blocks of the bounds kernel
    points[17321, 1] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        find_neighbours(points, 0.1)


def test_pair_flags_are_the_neighbours_flags():
    points = np.random.default_rng(2).uniform(0.0, 1.0, (3000, 3))
    found = find_neighbours(points, 0.1)
    flag = np.random.default_rng(3).random(len(points)) < 0.3
    np.testing.assert_array_equal(found.pair_flags(flag), flag[found.indices])


@pytest.mark.parametrize("n", [0, 5, 50000])
def test_bounds_are_numpys_min_and_max(n):
    points = np.random.default_rng(n).normal(0.0, 1.0, (n, 3))
    lower, upper, finite = bounds(points)
    assert finite
    if n:
        np.testing.assert_array_equal(lower, points.min(axis=0))
        np.testing.assert_array_equal(upper, points.max(axis=0))


def test_a_selection_of_rows_is_the_search_of_the_selected_points():
    # Rows of a subset, renumbered as the subset's points and without the neighbours outside it, are what the search
    # finds among the subset's points alone; each pair brings the pair it came from (here: its distance)
    rng = np.random.default_rng(4)
    points = rng.uniform(0.0, 1.0, (2000, 2))
    found = find_neighbours(points, 0.06)
    subset = rng.permutation(len(points))[:1200]
    renumber = np.full(len(points), -1)
    renumber[subset] = np.arange(len(subset))
    selected, pairs = found.select(subset, renumber)
    alone = find_neighbours(points[subset], 0.06)
    np.testing.assert_array_equal(selected.offsets, alone.offsets)
    np.testing.assert_array_equal(selected.indices, alone.indices)
    distance = np.linalg.norm(points[found.indices] - points[found.owner], axis=1)
    np.testing.assert_array_equal(
        distance[pairs], np.linalg.norm(points[subset][alone.indices] - points[subset][alone.owner], axis=1)
    )
    empty, none = found.select(np.zeros(0, int), renumber)
    assert empty.offsets.tolist() == [0] and len(none) == 0
