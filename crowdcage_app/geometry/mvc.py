"""Mean value coordinates of points with respect to a polygon (eq. 3 of the paper).

For a point ``p`` and a polygon ``v_0 .. v_{m-1}``, let ``s_i = v_i - p``,
``r_i = |s_i|`` and ``alpha_i`` the signed angle at ``p`` from ``s_i`` to ``s_{i+1}``.
Then ``w_i = (tan(alpha_{i-1} / 2) + tan(alpha_i / 2)) / r_i`` and
``lambda_i = w_i / sum_j w_j`` (Floater 2003).  Following Hormann & Floater 2006 the
half-angle tangent comes without trigonometry,

    tan(alpha_i / 2) = det(s_i, s_{i+1}) / (r_i r_{i+1} + s_i . s_{i+1})
                     = (r_i r_{i+1} - s_i . s_{i+1}) / det(s_i, s_{i+1}),

and with signed angles the coordinates are defined everywhere off the boundary, also
outside the polygon and for concave polygons (where some weights are negative).  They
sum to one and reproduce affine maps exactly.

On the boundary we use the limit: linear interpolation between the two endpoints of
the edge the point lies on, the unit vector at a vertex.

Speed: every point is one pass over the polygon's vertices in compiled code
(:func:`.mvc_kernel.mvc_block`, numba), from direct differences with whichever tangent
form is stable, over blocks of points spread over threads (the kernel releases the
GIL).  Points where that fails -- on the boundary, or overflowing right next to it --
are recomputed (:func:`_robust_mvc`) and get the limit values.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..threads import usable_cpus

# In units of the polygon's size (coordinates are centred and scaled first): closer
# to the boundary than this, a point the kernel could not do gets the boundary limit.
ON_BOUNDARY = 1e-12


def mean_value_coordinates(points: np.ndarray, polygon: np.ndarray, chunk: int = 2048,
                           workers: int | None = None) -> np.ndarray:
    """Mean value coordinates of ``points`` with respect to ``polygon``.

    Parameters
    ----------
    points : (k, 2) float64
        Query points, anywhere in the plane.
    polygon : (m, 2) float64
        Simple polygon, open (first vertex not repeated), either orientation, m >= 3.
    chunk : int
        Points per block handed to a thread.
    workers : int, optional
        Threads; default: the CPUs this process may use.

    Returns
    -------
    (k, m) float64
        Row ``i`` holds the coordinates of ``points[i]``: they sum to one and
        ``coords @ polygon == points``.  Never NaN or infinite.
    """
    points = _xy(points, "points")
    polygon = _xy(polygon, "polygon")
    m, k = len(polygon), len(points)
    if m < 3:
        raise ValueError(f"polygon: needs at least 3 vertices, got {m}")
    if chunk < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = float(np.abs(polygon - center).max())
    if not radius > 0:
        raise ValueError("polygon: all vertices coincide")
    # A power of two, so that scaling adds no rounding.
    scale = 2.0 ** np.ceil(np.log2(radius))
    v = (polygon - center) / scale
    p = (points - center) / scale
    from .mvc_kernel import mvc_block    # numba's import is half a second: here only

    out = np.empty((k, m), dtype=np.float64)
    bad = np.zeros(k, dtype=bool)
    blocks = [slice(s, min(s + chunk, k)) for s in range(0, k, chunk)]
    n_workers = max(1, min(workers or usable_cpus(), len(blocks)))

    def work(first: int) -> None:
        for block in blocks[first::n_workers]:
            mvc_block(p[block], v, out[block], bad[block])

    if n_workers <= 1:
        work(0)
    else:
        with ThreadPoolExecutor(n_workers) as pool:
            list(pool.map(work, range(n_workers)))
    fix = np.flatnonzero(bad)
    if len(fix):
        out[fix] = _robust_mvc(p[fix], v)
    return out


def warm_up() -> None:
    """Load the compiled kernel now: numba's import and its cached machine code take a
    few tenths of a second, which the editor spends in the background at start instead
    of in the first lasso."""
    mean_value_coordinates(np.array([[0.25, 0.25]]), np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))


def _robust_mvc(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coordinates from direct differences, stable up to the boundary, limits on it.

    Parameters
    ----------
    p : (f, 2) float64
        Points in the centred, scaled frame of :func:`mean_value_coordinates`.
    v : (m, 2) float64
        Polygon in the same frame.

    Returns
    -------
    (f, m) float64
    """
    s = v[None, :, :] - p[:, None, :]
    s1 = np.roll(s, -1, axis=1)
    r = np.hypot(s[..., 0], s[..., 1])
    rr = r * np.roll(r, -1, axis=1)
    det = s[..., 0] * s1[..., 1] - s[..., 1] * s1[..., 0]
    dot = np.einsum("fij,fij->fi", s, s1)
    # Distance to each edge, and where along it the nearest point lies.
    edge = np.roll(v, -1, axis=0) - v
    length2 = np.einsum("ij,ij->i", edge, edge)
    along = np.clip(np.divide(-np.einsum("fij,ij->fi", s, edge), length2,
                              out=np.zeros_like(r), where=length2 > 0), 0.0, 1.0)
    gap = np.hypot(s[..., 0] + along * edge[:, 0], s[..., 1] + along * edge[:, 1])
    nearest = gap.argmin(axis=1)
    rows = np.arange(len(p))
    with np.errstate(divide="ignore", invalid="ignore"):
        # Each form is only used where its denominator cannot cancel.
        tan = np.where(dot > 0, det / (rr + dot), (rr - dot) / det)
        w = (np.roll(tan, 1, axis=1) + tan) / r
        coords = w / w.sum(axis=1, keepdims=True)
    # Off the boundary only an edge far shorter than the polygon can still overflow;
    # such a point is as good as on it.
    on = (gap[rows, nearest] <= ON_BOUNDARY) | ~np.isfinite(coords).all(axis=1)
    t = along[rows[on], nearest[on]]
    coords[on] = 0.0
    coords[rows[on], nearest[on]] = 1.0 - t
    coords[rows[on], (nearest[on] + 1) % len(v)] += t
    return coords


def _xy(a: np.ndarray, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name}: expected shape (n, 2), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: contains NaN or infinity")
    return a

