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

Speed: the first form only breaks down on the boundary, so it is evaluated for all
points at once, as three small matrix products (``det``, the dot product and ``r^2``
are affine in ``(p, |p|^2)``) over chunks of points, in a flat layout where the
neighbour of every entry is the next one in memory, spread over threads (numpy and
BLAS release the GIL).  Points where that is ill-conditioned -- near an edge, where
``r r + s.s`` cancels, or near a vertex, where the expanded ``r^2`` cancels -- are
recomputed from direct differences with whichever tangent form is stable, and points
on the boundary get the limit values.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..threads import usable_cpus

# In units of the polygon's size (coordinates are centred and scaled first):
ON_BOUNDARY = 1e-12   # closer to the boundary than this: the boundary limit
# The fast form is recomputed where r_i r_{i+1} + s_i . s_{i+1} (absolute error a few
# machine epsilons) is below _MIN_DEN: near an edge (alpha near pi) or a vertex (r
# small; there r, from the cancelling expanded r^2, is inexact too).  Elsewhere tan
# keeps ~11 digits, and the error of r near a vertex is damped by r in the result.
_MIN_DEN = 1e-4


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
        Points per block; work memory is about ``32 * chunk * (m + 2)`` bytes per worker.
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
    out = np.empty((k, m), dtype=np.float64)
    blocks = [slice(s, min(s + chunk, k)) for s in range(0, k, chunk)]
    n_workers = max(1, min(workers or usable_cpus(), len(blocks)))
    fast = _FastMVC(v, chunk)

    def work(first: int) -> None:
        buffers = fast.buffers()
        for block in blocks[first::n_workers]:
            fast(p[block], out[block], buffers)

    if n_workers <= 1:
        work(0)
    else:
        with ThreadPoolExecutor(n_workers) as pool:
            list(pool.map(work, range(n_workers)))
    return out


class _FastMVC:
    """The expanded first form over a block of points, with a per-point fallback.

    Columns of the flat ``(c, m + 2)`` layout are the vertices ``v_{m-1}, v_0, ...,
    v_{m-1}, v_0``, and a pair quantity (``det``, ``s.s``, ``tan``) at column ``j``
    belongs to columns ``j, j + 1``: the edges before and after vertex ``i`` (column
    ``i + 1``) sit at columns ``i`` and ``i + 1``.  Every operation is then one pass over
    contiguous memory with the neighbour one entry on.  The last column's pair (with
    the next row's first) is garbage and never read.
    """

    def __init__(self, v: np.ndarray, chunk: int) -> None:
        m = len(v)
        self.v, self.m, self.width, self.chunk = v, m, m + 2, chunk
        ext = np.concatenate([v[-1:], v, v[:1]])
        nxt = np.concatenate([v, v[:2]])
        pair = ext + nxt
        # Rows multiply (px, py, 1, px^2 + py^2).
        self.det = np.stack([ext[:, 1] - nxt[:, 1], nxt[:, 0] - ext[:, 0],
                             ext[:, 0] * nxt[:, 1] - ext[:, 1] * nxt[:, 0], np.zeros(m + 2)])
        self.dot = np.stack([-pair[:, 0], -pair[:, 1], np.einsum("ij,ij->i", ext, nxt),
                             np.ones(m + 2)])
        # The garbage pair gets det = 0 and s.s = 1, so it never looks ill-conditioned.
        self.det[:, -1] = 0.0
        self.dot[:, -1] = (0.0, 0.0, 1.0, 0.0)
        self.r2 = np.stack([-2.0 * ext[:, 0], -2.0 * ext[:, 1], np.einsum("ij,ij->i", ext, ext),
                            np.ones(m + 2)])
        self.ones = np.ones(m)

    def buffers(self) -> list[np.ndarray]:
        """Work arrays of one thread: ``(chunk, 4)`` inputs, four flat blocks."""
        size = self.chunk * self.width
        return [np.empty((self.chunk, 4))] + [np.empty(size) for _ in range(4)]

    def __call__(self, p: np.ndarray, out: np.ndarray, buffers: list[np.ndarray]) -> None:
        c, width, m = len(p), self.width, self.m
        n = c * width
        lift = buffers[0][:c]
        r, det, den, tmp = (b[:n] for b in buffers[1:])
        lift[:, :2] = p
        lift[:, 2] = 1.0
        np.einsum("ij,ij->i", p, p, out=lift[:, 3])
        with np.errstate(all="ignore"):   # boundary points divide by zero; redone below
            np.matmul(lift, self.r2, out=r.reshape(c, width))
            np.sqrt(r, out=r)
            np.matmul(lift, self.det, out=det.reshape(c, width))
            np.matmul(lift, self.dot, out=den.reshape(c, width))
            # Entry j of a pair quantity belongs to the pair (j, j + 1).
            np.multiply(r[:-1], r[1:], out=tmp[:-1])
            den[:-1] += tmp[:-1]
            tan = np.divide(det, den, out=det)
            w = tmp
            np.add(tan[:-2], tan[1:-1], out=w[1:-1])
            w[1:-1] /= r[1:-1]
            w = w.reshape(c, width)[:, 1:m + 1]
            total = w @ self.ones
            np.divide(w, total[:, None], out=out)
        # NaN fails every comparison, so it is caught too.
        if den.min() >= _MIN_DEN and np.isfinite(total).all():
            return
        good = (den.reshape(c, width)[:, :m + 1] >= _MIN_DEN).all(axis=1) & np.isfinite(total)
        bad = np.flatnonzero(~good)
        out[bad] = _robust_mvc(p[bad], self.v)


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

