"""Distances to the polyline through waypoints: the independent measure of a blend's deviation."""
import numpy as np


def polyline_distance(points: np.ndarray, waypoints: np.ndarray,
                      chunk: int = 500) -> np.ndarray:
    """(K,) distance of each point (K, n) to the polyline through waypoints (M, n), `chunk`
    points at a time (the (chunk, M, n) intermediate of 20,000 points and 600 waypoints at once
    would be GBs)."""
    return np.concatenate([_distance(points[k:k + chunk], waypoints)
                           for k in range(0, len(points), chunk)] or [np.zeros(0)])


def _distance(points: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    a, b = waypoints[:-1], waypoints[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    rel = points[:, None, :] - a[None]
    t = np.clip(np.sum(rel * ab[None], axis=2) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)
