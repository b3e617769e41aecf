"""The solver grid's points (grid.py): none closer than MIN_SPACING, the ones it must keep kept."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from totp_ros.core.grid import MIN_SPACING, SQUARED_FRACTION, _squared_ends, distinct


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
