"""plot.py in-process: the motion cones' L and U against the solver's own profile, the forward
curves, and plot_result's guard against a picture drawn under the wrong limits."""
import numpy as np
import pytest

from totp_ros.config import load_retimer
from totp_ros.core.constraints import path_rows
from totp_ros.core.retimer import Retimer
from totp_ros.plot import forward_curve, plot_result, sdd_bounds
from test_cli import PARAMS, WAYPOINTS, png_size


@pytest.fixture(scope='module')
def panda():
    """config/panda.yaml without its jerk limits: these tests are of the phase plane of the
    jerk-free solver (test_jerk.py draws a jerk-limited result)."""
    retimer = load_retimer(PARAMS)
    return Retimer(retimer.limits.without_jerk(), retimer.dynamics)


def test_profile_lies_in_the_motion_cones_and_cones_close_above_the_mvc(panda):
    result = panda.retime(WAYPOINTS)
    profile = result.profile
    q, dq, ddq = result.path.derivatives(profile.s)
    rows = path_rows(panda.limits, panda.dynamics, q, dq, ddq)
    index = np.arange(len(profile.s) - 1)
    L, U = sdd_bounds(rows, index, profile.x[:-1])
    start = profile.sdd_start  # sdd runs linearly along a segment, from this at its start
    scale = np.abs(start).max()
    # each segment's sdd at its start is admissible at its first grid point (the solver holds
    # both ends, each with its own sdd)
    assert np.all(start >= L - 1e-6 * scale) and np.all(start <= U + 1e-6 * scale)
    # strictly inside the MVC there is a cone; above it there is none
    L, U = sdd_bounds(rows, index, 0.5 * profile.mvc[:-1])
    assert np.all(L <= U)
    L, U = sdd_bounds(rows, index, 1.01 * profile.mvc[:-1])
    assert np.all(L > U)


def test_forward_curve_from_the_start_follows_the_profile_and_stays_below_the_mvc(panda):
    result = panda.retime(WAYPOINTS)
    profile = result.profile
    q, dq, ddq = result.path.derivatives(profile.s)
    rows = path_rows(panda.limits, panda.dynamics, q, dq, ddq)
    s, x = forward_curve(profile.s, rows, profile.mvc, 0, 0.0)
    assert len(s) > 5 and np.all(np.diff(s) > 0)
    inside = np.searchsorted(profile.s, s[:-1])
    assert np.all(x[:-1] <= profile.mvc[inside] * (1 + 1e-6))
    # the profile starts by accelerating at U: the curve and the profile agree there
    np.testing.assert_allclose(x[:4], profile.x[:4], rtol=1e-6, atol=1e-12)


def test_plot_result_draws_with_scaled_limits_and_refuses_the_wrong_ones(panda, tmp_path):
    result = panda.retime(WAYPOINTS[:3], velocity_scaling=0.5, effort_scaling=0.5)
    scaled = panda.limits.scaled(0.5, 1.0, 0.5)
    out = plot_result(result, panda, tmp_path / 'sub' / 'p.png', 'panda', limits=scaled, dpi=40)
    assert out == tmp_path / 'sub' / 'p.png' and png_size(out) == (600, 320)
    with pytest.raises(ValueError, match='not retimed under these limits'):
        plot_result(result, panda, tmp_path / 'q.png', 'panda')
    assert not (tmp_path / 'q.png').exists()


def test_blends_are_shaded_where_the_path_runs_on_them(panda, tmp_path):
    import matplotlib.colors
    import matplotlib.image
    from totp_ros.plot import BLEND_COLOUR
    gold = np.array(matplotlib.colors.to_rgb(BLEND_COLOUR))
    shade = 1 - 0.18 * (1 - gold)  # the blend's span, alpha 0.18, over the white axes
    counts = {}
    for kind in ('blend', 'spline'):
        result = panda.retime(WAYPOINTS, path_interpolation=kind)
        out = plot_result(result, panda, tmp_path / f'{kind}.png', 'panda', dpi=40)
        pixels = matplotlib.image.imread(out)[..., :3]
        counts[kind] = int(np.sum(np.all(np.abs(pixels - shade) < 0.01, axis=2)))
        assert len(result.path.blend_intervals) == (2 if kind == 'blend' else 0)
    assert counts['blend'] > 100 and counts['spline'] == 0
