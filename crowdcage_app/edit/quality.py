"""Quality figures of an edited scene, for edit reports and the editor's overlay."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..scene.model import Cage, Scene, SpatialInteractions
from ..solve.snapback import edge_ratios as snapback_edge_ratios
from ..solve.snapback import polygon_edges
from ..solve.temporal_rows import interval_ratios
from ..scene.paths import from_local, tangents_at
from ..scene.sampling import positions_at
from ..scene.validate import first_time_reversal


def edge_ratios(cage: Cage) -> np.ndarray:
    """Each boundary edge now over its rest shape, ``(m,)``: the snapback's measure.

    Spatial: length ratios (eq. 8).  Temporal: signed interval ratios along time
    (eq. 11); an edge spanning less than 1% of the cage's time extent has no tempo to
    keep (the temporal snapback bounds it in absolute terms) and counts as 1.
    """
    rest, now = cage.boundary, cage.current_boundary
    if cage.space == "temporal":
        ratios = interval_ratios(now[:, 0], rest[:, 0])
        short = np.abs(np.roll(rest[:, 0], -1) - rest[:, 0]) < 0.01 * np.ptp(rest[:, 0])
        return np.where(short, 1.0, ratios)
    return snapback_edge_ratios(now, rest, polygon_edges(len(rest)))


def spatial_residuals(points: np.ndarray, offsets: np.ndarray, inter: SpatialInteractions,
                      index: np.ndarray | None = None) -> np.ndarray:
    """Violation of eq. (1), metres: the larger of its two lines (``c`` seen from ``b``,
    ``d`` from ``a``).

    Parameters
    ----------
    points : (P, 2) float64
    offsets : (N + 1,) int64
    inter : SpatialInteractions, K of them
    index : (q,) int64, optional
        Only these interactions (default: all).

    Returns
    -------
    (q,) float64, or (K,) float64
    """
    index = np.arange(len(inter)) if index is None else np.asarray(index, dtype=np.int64)
    a, i, b, j = inter.a[index], inter.i[index], inter.b[index], inter.j[index]
    pa, pb = points[offsets[a] + i], points[offsets[b] + j]
    ra = pa - pb - from_local(inter.c[index], tangents_at(points, offsets, b, j))
    rb = pb - pa - from_local(inter.d[index], tangents_at(points, offsets, a, i))
    return np.maximum(np.hypot(*ra.T), np.hypot(*rb.T))


def changed_interactions(before: np.ndarray, after: np.ndarray, offsets: np.ndarray,
                         inter: SpatialInteractions, index: np.ndarray,
                         tol: float = 1e-6) -> np.ndarray:
    """The interactions ``index`` whose eq. (1) residual an edit changed by over ``tol`` m.

    Parameters
    ----------
    before, after : (P, 2) float64
        The scene's points before and after the edit.
    offsets : (N + 1,) int64
    inter : SpatialInteractions
    index : (q,) int64

    Returns
    -------
    (r,) int64
        A subset of ``index``, ascending.
    """
    index = np.asarray(index, dtype=np.int64)
    change = np.abs(spatial_residuals(after, offsets, inter, index)
                    - spatial_residuals(before, offsets, inter, index))
    return np.sort(index[change > tol])


def interaction_residuals(scene: Scene) -> dict[str, float]:
    """Largest violation of eq. (1) in metres and of eq. (2) in seconds (0 when none)."""
    out = {"spatial_max_m": 0.0, "temporal_max_s": 0.0}
    if len(scene.spatial):
        out["spatial_max_m"] = float(spatial_residuals(scene.points, scene.offsets,
                                                       scene.spatial).max())
    inter = scene.temporal
    if len(inter):
        ta = scene.times[scene.offsets[inter.a] + inter.i]
        tb = scene.times[scene.offsets[inter.b] + inter.j]
        out["temporal_max_s"] = float(np.abs(ta - tb - inter.g).max())
    return out


def min_distance(scene: Scene, step: float = 0.2) -> float:
    """Smallest distance between two characters present at the same sampled time.

    Times are sampled every ``step`` seconds over the scene; ``inf`` with fewer than
    two characters present at any sample.
    """
    if scene.n_points == 0:
        return float("inf")
    best = float("inf")
    for t in np.arange(scene.times.min(), scene.times.max() + step / 2, step):
        pos, _, present = positions_at(scene, float(t))
        pos = pos[present]
        if len(pos) < 2:
            continue
        d, _ = cKDTree(pos).query(pos, k=2)
        best = min(best, float(d[:, 1].min()))
    return best


def time_monotonic(scene: Scene) -> bool:
    """True when every character's reference times strictly increase."""
    return first_time_reversal(scene.times, scene.offsets) is None
