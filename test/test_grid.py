"""The solver grid's points (grid.py): none closer than MIN_SPACING, the ones it must keep kept."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from totp_ros.core.grid import (KNOT_SNAP, MIN_SPACING, SQUARED_FRACTION, TRANSITION_SPACINGS,
                               _snapped, _squared_ends,
                               _with_transitions, distinct)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(data=st.data(), count=st.integers(2, 40))
def test_distinct_merges_runs_of_close_points_and_keeps_what_it_must(data, count):
    points = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=count, max_size=count)))
    # near-duplicates: some points again, a few ulps to below MIN_SPACING away, in runs
    offsets = np.array(data.draw(st.lists(st.sampled_from([1e-17, 2e-16, 3e-13, 9e-13]),
                                          min_size=count, max_size=count)))
    close = np.clip(np.concatenate([points, points + offsets, points + 2 * offsets]), 0, 1)
    keep = close[data.draw(st.lists(st.integers(0, len(close) - 1), max_size=3))]
    out = distinct(close, keep=keep)
    assert np.all(np.diff(out) > 0)
    assert set(keep) | {0.0, 1.0} <= set(out)
    # closer than MIN_SPACING only where both are points it had to keep
    tight = np.flatnonzero(np.diff(out) < MIN_SPACING)
    kept = np.union1d(keep, [0.0, 1.0])
    assert np.all(np.isin(out[tight], kept) & np.isin(out[tight + 1], kept))
    # every point given is within a run of a point kept: runs here span under 3 * 9e-13
    nearest = np.min(np.abs(close[:, None] - out[None, :]), axis=1)
    assert np.all(nearest < 3 * MIN_SPACING)


def test_distinct_leaves_spaced_points_as_they_are():
    s = np.linspace(0.0, 1.0, 401)
    assert np.array_equal(distinct(s), s)


def test_a_rest_end_is_graded_from_the_grid_spacing_not_a_close_pair_of_points():
    # a knot kept as a grid point 3e-17 from another, where the quadratic grading of a rest end
    # takes its spacing from: it asked for 2.9e15 points (numpy's MemoryError; fuzzing, a dense
    # blended Panda path with motor lines)
    s = np.linspace(0.0, 1.0, 401)
    at = np.searchsorted(s, SQUARED_FRACTION)
    s = np.sort(np.append(s, s[at] + 3e-17))
    graded = _squared_ends(s, (True, True))
    # 2 R / h points in each squared part, h the grid's 1/400: about 40, not 1e15
    assert len(graded) < len(s) + 2 * 2 * SQUARED_FRACTION * 400
    assert np.all(np.diff(graded) > 0) and graded[0] == 0.0 and graded[-1] == 1.0


def _density_at(edges, values, s):
    """The piecewise-constant density (values on [edges[k], edges[k+1])) at points s."""
    widths = np.diff(edges)
    k = np.searchsorted(edges, s, side="right") - 1
    # an empty zone (width 0) is no interval: take the next one with width
    nonempty = np.flatnonzero(widths > 0)
    k = nonempty[np.clip(np.searchsorted(nonempty, k), 0, len(nonempty) - 1)]
    return values[k]


@settings(max_examples=200, deadline=None, derandomize=True)
@given(data=st.data(), count=st.integers(1, 12))
def test_transition_zones_give_a_break_the_denser_side_and_no_more(data, count):
    """Around every break, within TRANSITION_SPACINGS spacings of the denser side (in the two
    intervals that meet there), the density is the denser one; elsewhere an interval keeps its
    own (or, too short for its zones, the densest of it and its neighbours): never coarser than
    asked, never denser than the old whole-interval maximum of the neighbours."""
    widths = np.array(data.draw(st.lists(st.floats(1e-4, 1.0), min_size=count, max_size=count)))
    breaks = np.concatenate([[0.0], np.cumsum(widths)]) / widths.sum()
    density = np.array(data.draw(st.lists(st.floats(10.0, 1e5), min_size=count,
                                          max_size=count)))
    edges, values = _with_transitions(breaks, density)
    assert edges[0] == 0.0 and edges[-1] == breaks[-1] and np.all(np.diff(edges) >= 0)
    neighbours = np.max([density, np.r_[density[1:], 0.0], np.r_[0.0, density[:-1]]], axis=0)
    probe = np.sort(np.random.default_rng(count).uniform(0, 1, 2000))
    k = np.clip(np.searchsorted(breaks, probe, side="right") - 1, 0, count - 1)
    got = _density_at(edges, values, probe)
    assert np.all(got >= density[k]) and np.all(got <= neighbours[k])
    for j in range(1, count):
        dense = max(density[j - 1], density[j])
        near = (np.abs(probe - breaks[j]) < TRANSITION_SPACINGS / dense) & (
            (k == j - 1) | (k == j))
        assert np.all(got[near] >= dense)
    # the grid's total count is at most the old one's
    old = np.sum(widths / widths.sum() * neighbours)
    assert np.sum(np.diff(edges) * values) <= old * (1 + 1e-12)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(data=st.data(), count=st.integers(3, 200))
def test_a_point_near_a_knot_moves_away_from_it(data, count):
    """_snapped: a knot kept in the grid leaves no segment under KNOT_SNAP of the spacing
    beside it (a knot 6e-7 from a grid point made a segment whose sdd spiked; a point that
    close moves to halfway to the point beyond the knot), nor longer than the spacing; the
    grid's ends stay, and no point moves that is not that close to a knot."""
    grid = np.linspace(0.0, 1.0, count)
    h = grid[1]
    offsets = np.array(data.draw(st.lists(st.sampled_from([1e-9, 1e-6, 0.1, 0.3, 0.6, -1e-7,
                                                           -0.2]), min_size=1, max_size=5)))
    at = np.array(data.draw(st.lists(st.integers(1, count - 2), min_size=len(offsets),
                                     max_size=len(offsets))))
    knots = np.unique(grid[at] + offsets * h)
    out = distinct(_snapped(grid, knots), keep=knots)
    assert out[0] == 0.0 and out[-1] == 1.0 and set(knots) <= set(out)
    beside = np.searchsorted(out, knots)
    short = np.minimum(np.diff(out)[beside - 1], np.diff(out)[np.minimum(beside, len(out) - 2)])
    lone = np.array([np.sum(np.abs(knots - k) < 2 * h) == 1 for k in knots])  # no knot beside
    long = np.maximum(np.diff(out)[beside - 1], np.diff(out)[np.minimum(beside, len(out) - 2)])
    assert np.all(short[lone] >= KNOT_SNAP * h * (1 - 1e-9))
    assert np.all(long[lone] <= h * (1 + 1e-9))
    moved = np.setdiff1d(grid, out)
    assert all(np.min(np.abs(knots - m)) < KNOT_SNAP * h for m in moved)
