"""The solver's grid in s, chosen from the path's third derivative."""
from __future__ import annotations

import numpy as np

from .errors import RetimingError
from .path import Path

# Limits hold exactly at every grid point. In between, a joint acceleration q'' x + q' u (u
# constant on a segment, x linear in s) is quadratic in s and can exceed its limit by about
# 5/8 ds^2 |q'''| |u|, with q''' constant on each spline interval. Each interval's spacing keeps
# that below GRID_EXCESS of the limit, taking |u| <= limit / |q'| and |q'| about the path length
# (chord-length knots make the path speed nearly constant). 2.5e-4 leaves a factor 4 to the
# 1e-3 the output promises, for the effort rows, whose curvature this only tracks.
GRID_EXCESS = 2.5e-4
# At least this many points along the whole path (the duration's discretisation error falls as
# ds^2; see the tests against the closed forms) and this many segments between waypoints.
MIN_GRID_POINTS = 400
MIN_SEGMENTS_PER_INTERVAL = 2
# The solver's work is linear in the grid; this bounds it (about 2 s and 1 GB at the most). A
# path that needs more bends too sharply between some waypoints to be followed.
MAX_GRID_POINTS = 200_000


def solver_grid(path: Path, min_points: int = MIN_GRID_POINTS) -> np.ndarray:
    """Grid in s (G,) holding every knot, each knot interval split evenly."""
    h = np.diff(path.knots)
    length = np.linalg.norm(np.diff(path.waypoints, axis=0), axis=1).sum()
    jerk = 6 * np.abs(path.spline.c[0]).max(axis=1)  # max_j |q_j'''| on each interval
    with np.errstate(divide="ignore"):
        spacing = np.sqrt(8 * GRID_EXCESS * length / (5 * jerk))
    counts = np.maximum.reduce([np.full(len(h), float(MIN_SEGMENTS_PER_INTERVAL)),
                                np.ceil(h * min_points), np.ceil(h / spacing)]).astype(int)
    if counts.sum() > MAX_GRID_POINTS:
        k = int(np.argmax(counts / h))
        given = path.source_index
        before = given[: k + 1][given[: k + 1] >= 0][-1]
        raise RetimingError(
            f"the path bends too sharply near waypoint {before} (third derivative up to "
            f"{jerk.max():.3g} rad per unit s^3) to be retimed on at most {MAX_GRID_POINTS} "
            "grid points: smooth or thin out the waypoints there")
    first = np.repeat(np.cumsum(counts) - counts, counts)
    step = np.arange(counts.sum()) - first
    grid = np.repeat(path.knots[:-1], counts) + step * np.repeat(h / counts, counts)
    return np.append(grid, path.knots[-1])
