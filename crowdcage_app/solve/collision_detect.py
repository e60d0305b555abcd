"""Collision detection between characters (section 6 of the paper), for large crowds.

Two characters *collide* when, at some frame time of either of them while both are
present, their positions are closer than the radius ``r`` (the other one linearly
interpolated onto that time).  That is the definition every function here answers to,
at the full frame rate; the coarse stages only decide where to look.

1. :func:`subsample`: every path becomes a piecewise-linear curve through its positions
   at the whole seconds of one global clock (``step``, 1 s as in the paper), plus its
   first and last frame.  Because the clock is shared, the segments of all characters
   fall into the same time windows ``[k step, (k + 1) step]``, and two segments of one
   window describe two points moving over (nearly) the same time.
2. Each segment also carries its *chord error* ``e``: how far the real frames stray
   from the straight chord at the same times.  The distance of the real positions is
   then at least the chord distance minus ``e_a + e_b``, so testing the chords against
   ``r + e_a + e_b`` misses no collision.
3. :func:`candidate_segments`: the pairs to test come from one ``cKDTree`` over
   ``(mid x, mid y, window * gap)``: windows are ``gap`` apart on the third axis, more
   than the search radius, so only segments of the same window pair up, and only the
   ones close in space.  Never all pairs.
4. :func:`closest_approach`: the paper's ``t_min`` minimising
   ``|(p_a + t d_a) - (p_b + t d_b)|`` over the two segments' common time; when it falls
   outside ``[0, 1]`` the per-vertex distances decide (the nearer end).
5. :func:`frame_distances`: the windows that pass are checked at every frame of both
   characters, and the colliding frames are grouped into :class:`Collisions` events
   (one per pair and run of consecutive windows), each with the exact frame ``t_min``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree

from ..scene.model import SceneError


class CollisionError(SceneError):
    """Collision avoidance was asked something impossible; the message names the value."""


@dataclass(frozen=True)
class Tracks:
    """Paths and time tracks in CSR layout with a search key for interpolation.

    ``key = (times - base) + character * span`` increases through the whole array
    (times increase within a character and ``span`` exceeds every track), so one
    ``searchsorted`` finds the frame before any ``(character, time)`` query.

    Attributes
    ----------
    points : (P, 2) float64
    times : (P,) float64
    offsets : (N + 1,) int64
    key : (P,) float64
    base, span : float
    """

    points: np.ndarray
    times: np.ndarray
    offsets: np.ndarray
    key: np.ndarray
    base: float
    span: float

    @classmethod
    def build(cls, points: np.ndarray, times: np.ndarray, offsets: np.ndarray,
              headroom: float = 0.0) -> "Tracks":
        """Tracks over ``points (P, 2)`` and ``times (P,)`` (float64 inputs are not
        copied); ``headroom`` seconds leave room for :meth:`retimed` to move times
        past the latest one."""
        offsets = np.asarray(offsets, dtype=np.int64)
        times = np.asarray(times, dtype=np.float64)
        base = float(times.min()) if len(times) else 0.0
        span = (float(np.ptp(times)) if len(times) else 0.0) + 2.0 + float(headroom)
        owner = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
        return cls(np.asarray(points, dtype=np.float64), times, offsets,
                   (times - base) + owner * span, base, span)

    def retimed(self, c: int) -> None:
        """Update the search key of character ``c`` after its times changed in place.

        The new times must stay increasing, no earlier than ``base`` and less than
        ``span - 2`` after it (the ``headroom`` given to :meth:`build`).  Updating one
        character instead of building anew keeps a planner that moves one walker at
        a time from costing the whole crowd per walker.
        """
        lo, hi = self.offsets[c], self.offsets[c + 1]
        self.key[lo:hi] = (self.times[lo:hi] - self.base) + c * self.span

    @property
    def n_characters(self) -> int:
        return len(self.offsets) - 1

    @property
    def first(self) -> np.ndarray:
        """First frame time of every character, ``(N,)``."""
        return self.times[self.offsets[:-1]]

    @property
    def last(self) -> np.ndarray:
        """Last frame time of every character, ``(N,)``."""
        return self.times[self.offsets[1:] - 1]

    def query_key(self, chars: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The search key of ``(chars, t)``, broadcast: ``(...)`` float64."""
        return (np.asarray(t, dtype=np.float64) - self.base) + np.asarray(chars) * self.span

    def frames_between(self, chars: np.ndarray, lo: np.ndarray, hi: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``start:stop`` of each character's frames with ``lo <= t <= hi``: two ``(k,)``."""
        first, last = self.first[chars], self.last[chars]
        # Clipped to the track: a key before its first frame would land in the
        # previous character's rows.
        start = np.searchsorted(self.key, self.query_key(chars, np.maximum(lo, first)), side="left")
        stop = np.searchsorted(self.key, self.query_key(chars, np.minimum(hi, last)), side="right")
        return start, np.maximum(stop, start)

    def at(self, chars: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions of characters ``chars`` at times ``t`` (same shape ``(...)``).

        Linear between the two frames around ``t``, the end frame beyond the ends.

        Returns
        -------
        positions : (..., 2) float64
        present : (...) bool
            ``first <= t <= last`` of the character.
        """
        from . import collision_kernels
        chars, t = np.broadcast_arrays(np.asarray(chars, dtype=np.int64),
                                       np.asarray(t, dtype=np.float64))
        positions, present = collision_kernels.interpolate(
            self.points, self.times, self.offsets, self.key, self.base, self.span,
            np.ascontiguousarray(chars).ravel(), np.ascontiguousarray(t).ravel())
        return positions.reshape(t.shape + (2,)), present.reshape(t.shape)


@dataclass(frozen=True)
class Segments:
    """The subsampled piecewise-linear curves of all characters.

    Segment ``s`` of character ``char[s]`` runs from ``p0[s]`` at ``t0[s]`` to ``p1[s]``
    at ``t1[s]`` inside the clock window ``window[s]``; a character of one frame has
    one segment of zero duration, and so has the end of a track ending on a tick.

    Attributes
    ----------
    char, window : (S,) int64
    t0, t1 : (S,) float64
    p0, p1 : (S, 2) float64
    error : (S,) float64
        Largest distance of a real frame from the chord at the same time (metres).
    """

    char: np.ndarray
    window: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    error: np.ndarray

    def __len__(self) -> int:
        return len(self.char)


def subsample(tracks: Tracks, step: float = 1.0) -> Segments:
    """Piecewise-linear curves through each path at the whole ``step`` s of the clock.

    Parameters
    ----------
    tracks : Tracks
    step : float
        Clock period in seconds (the paper: one point per second).

    Returns
    -------
    Segments
        With the chord error of every segment.
    """
    first, last = tracks.first, tracks.last
    k_first = np.floor(first / step).astype(np.int64)
    # Clock ticks strictly inside (first, last); the two ends are knots of their own.
    k_last = np.ceil(last / step).astype(np.int64) - 1
    inner = np.maximum(k_last - k_first, 0)
    # A track ending exactly on a tick also gets a segment of zero duration in the window
    # that tick opens, where a track starting at that instant has its first segment.
    on_tick = (last > first) & (np.floor(last / step) * step == last)
    n_seg = np.where(last > first, inner + 1, 1) + on_tick
    seg_off = np.concatenate([[0], np.cumsum(n_seg)])
    char = np.repeat(np.arange(tracks.n_characters, dtype=np.int64), n_seg)
    j = np.arange(seg_off[-1]) - seg_off[char]
    window = k_first[char] + j
    t0 = np.where(j == 0, first[char], window * step)
    t1 = np.minimum((window + 1) * step, last[char])
    t1 = np.where(j == n_seg[char] - 1, last[char], t1)
    p0, _ = tracks.at(char, t0)
    p1, _ = tracks.at(char, t1)
    # Chord error: the segment of every frame (its clock window, counted from the
    # track's first), the chord there, the largest miss.
    owner = np.repeat(np.arange(tracks.n_characters, dtype=np.int64), np.diff(tracks.offsets))
    seg = seg_off[owner] + np.floor(tracks.times / step).astype(np.int64) - k_first[owner]
    seg = np.clip(seg, seg_off[owner], seg_off[owner + 1] - 1)
    dur = t1[seg] - t0[seg]
    w = np.divide(tracks.times - t0[seg], dur, out=np.zeros_like(dur), where=dur > 0)
    start, stop = np.take(p0, seg, axis=0), np.take(p1, seg, axis=0)
    miss = tracks.points - (start + w[:, None] * (stop - start))
    error = group_reduce(np.maximum, np.hypot(miss[:, 0], miss[:, 1]), seg, len(char), 0.0)
    return Segments(char, window, t0, t1, p0, p1, error)


def closest_approach(pa: np.ndarray, da: np.ndarray, pb: np.ndarray, db: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's ``t_min`` of two points moving along segments over the same time.

    Minimises ``|(pa + t da) - (pb + t db)|``.  When the minimiser lies outside
    ``[0, 1]`` the per-vertex distances (at ``t = 0`` and ``t = 1``) decide.

    Parameters
    ----------
    pa, da, pb, db : (k, 2) float64
        Start points and displacements over the common time.

    Returns
    -------
    t_min : (k,) float64
        In [0, 1].
    distance : (k,) float64
        Distance at ``t_min``.
    """
    d0 = pa - pb
    v = da - db
    vv = np.einsum("ij,ij->i", v, v)
    t = np.divide(-np.einsum("ij,ij->i", d0, v), vv, out=np.zeros(len(vv)), where=vv > 0)
    outside = (t < 0) | (t > 1)
    # Per-vertex fallback: the nearer of the two ends.
    end0 = np.hypot(d0[:, 0], d0[:, 1])
    d1 = d0 + v
    end1 = np.hypot(d1[:, 0], d1[:, 1])
    t = np.where(outside, np.where(end1 < end0, 1.0, 0.0), t)
    dt = d0 + t[:, None] * v
    return t, np.hypot(dt[:, 0], dt[:, 1])


def candidate_segments(segments: Segments, radius: float,
                       active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of segments of one window whose chords may come closer than ``radius``.

    Parameters
    ----------
    segments : Segments
    radius : float
    active : (N,) bool, optional
        Only characters marked here take part.

    Returns
    -------
    i, j : (c,) int64
        Segment indices with ``char[i] < char[j]``, the same window, overlapping times,
        and chord closest approach below ``radius + error[i] + error[j]``.
    """
    keep = np.arange(len(segments)) if active is None else np.flatnonzero(active[segments.char])
    if len(keep) < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    mid = 0.5 * (segments.p0[keep] + segments.p1[keep])
    half = 0.5 * np.hypot(*(segments.p1[keep] - segments.p0[keep]).T) + segments.error[keep]
    # Every point of a segment (and its real frames) is within `half` of its middle; one
    # search radius for all (the longest segment sets it: fine for walking crowds).
    reach = 2.0 * float(half.max()) + radius
    gap = 2.0 * reach + 1.0
    tree = cKDTree(np.c_[mid, segments.window[keep] * gap])
    pairs = tree.query_pairs(reach, output_type="ndarray")
    i, j = keep[pairs[:, 0]], keep[pairs[:, 1]]
    sep = np.hypot(*(mid[pairs[:, 0]] - mid[pairs[:, 1]]).T)
    near = sep <= half[pairs[:, 0]] + half[pairs[:, 1]] + radius
    i, j = i[near], j[near]
    swap = segments.char[i] > segments.char[j]
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    lo = np.maximum(segments.t0[i], segments.t0[j])
    hi = np.minimum(segments.t1[i], segments.t1[j])
    i, j, lo, hi = i[lo <= hi], j[lo <= hi], lo[lo <= hi], hi[lo <= hi]
    pa0, pa1 = _chord(segments, i, lo), _chord(segments, i, hi)
    pb0, pb1 = _chord(segments, j, lo), _chord(segments, j, hi)
    _, dist = closest_approach(pa0, pa1 - pa0, pb0, pb1 - pb0)
    hit = dist < radius + segments.error[i] + segments.error[j]
    return i[hit], j[hit]


def _chord(segments: Segments, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Position on the chord of segments ``s`` at times ``t``: ``(k, 2)``."""
    dur = segments.t1[s] - segments.t0[s]
    w = np.divide(t - segments.t0[s], dur, out=np.zeros_like(dur), where=dur > 0)
    p0, p1 = np.take(segments.p0, s, axis=0), np.take(segments.p1, s, axis=0)
    return p0 + w[:, None] * (p1 - p0)


@dataclass(frozen=True)
class Collisions:
    """Collision events: one per pair of characters and run of colliding windows.

    Attributes
    ----------
    a, b : (E,) int64
        Character indices (rows of the scene), ``a < b``.
    t_start, t_end : (E,) float64
        First and last colliding frame time.
    t_min : (E,) float64
        Frame time of the smallest distance.
    d_min : (E,) float64
        That distance, below the radius.
    """

    a: np.ndarray
    b: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    t_min: np.ndarray
    d_min: np.ndarray

    def __len__(self) -> int:
        return len(self.a)

    @classmethod
    def empty(cls) -> "Collisions":
        none = np.zeros(0)
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), none, none, none, none)

    def take(self, index: np.ndarray) -> "Collisions":
        """The events at ``index`` (an index array or a boolean mask)."""
        return Collisions(self.a[index], self.b[index], self.t_start[index], self.t_end[index],
                          self.t_min[index], self.d_min[index])

    def pairs(self) -> np.ndarray:
        """Distinct colliding pairs ``(q, 2)``, sorted."""
        return np.unique(np.c_[self.a, self.b], axis=0) if len(self) else np.zeros((0, 2), np.int64)


def expand_ranges(start: np.ndarray, stop: np.ndarray, stride: np.ndarray | int = 1
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Every ``k``-th integer of the ranges ``start[r]:stop[r]`` (``k = stride[r]``), flat.

    Parameters
    ----------
    start, stop : (R,) int64
    stride : (R,) int64 or int

    Returns
    -------
    row : (f,) int64
        The range each entry comes from, ascending.
    index : (f,) int64
        ``start[row] + j * stride[row]``.
    """
    stride = np.broadcast_to(np.asarray(stride, dtype=np.int64), np.shape(start))
    count = np.maximum(-((start - stop) // stride), 0)   # ceil((stop - start) / stride)
    row = np.repeat(np.arange(len(count)), count)
    j = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    return row, start[row] + j * stride[row]


def group_reduce(ufunc: np.ufunc, values: np.ndarray, rows: np.ndarray, n: int,
                 initial: float) -> np.ndarray:
    """``ufunc``-reduce ``values`` per row: ``(n,)``, ``initial`` for rows without values.

    ``rows`` must be ascending (as :func:`expand_ranges` gives them), so each row's
    values are one run and one ``reduceat`` does all rows.
    """
    out = np.full(n, initial, dtype=np.float64)
    if len(rows):
        cut = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        out[rows[cut]] = ufunc(ufunc.reduceat(values, cut), initial)
    return out


def frame_distances(tracks: Tracks, a: np.ndarray, b: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances of pairs at every frame of either character within ``[lo, hi]``.

    Parameters
    ----------
    tracks : Tracks
    a, b : (c,) int64
        Character pairs.
    lo, hi : (c,) float64
        Time span of each pair (within both characters' presence).

    Returns
    -------
    pair : (f,) int64
        Which input pair each frame belongs to.
    t : (f,) float64
        Frame time (a frame of ``a`` or of ``b``; the other one interpolated).
    distance : (f,) float64
    """
    pair, t, dist = [], [], []
    for own, other in ((a, b), (b, a)):
        which, rows = expand_ranges(*tracks.frames_between(own, lo, hi))
        there, _ = tracks.at(other[which], tracks.times[rows])
        gap = np.take(tracks.points, rows, axis=0) - there
        pair.append(which)
        t.append(tracks.times[rows])
        dist.append(np.hypot(gap[:, 0], gap[:, 1]))
    return np.concatenate(pair), np.concatenate(t), np.concatenate(dist)


def detect_collisions(tracks: Tracks, radius: float, step: float = 1.0,
                      active: np.ndarray | None = None) -> Collisions:
    """All collisions closer than ``radius``, exact at the frame rate.

    Parameters
    ----------
    tracks : Tracks
    radius : float
        Metres, > 0.
    step : float
        Subsampling clock period in seconds.
    active : (N,) bool, optional
        Only pairs of characters both marked here.

    Returns
    -------
    Collisions
        Sorted by pair, then time.
    """
    segments = subsample(tracks, step)
    i, j = candidate_segments(segments, radius, active)
    a, b = segments.char[i], segments.char[j]
    lo = np.maximum(segments.t0[i], segments.t0[j])
    hi = np.minimum(segments.t1[i], segments.t1[j])
    pair, t, dist = frame_distances(tracks, a, b, lo, hi)
    hit = dist < radius
    pair, t, dist = pair[hit], t[hit], dist[hit]
    if len(pair) == 0:
        return Collisions.empty()
    window = segments.window[i][pair]
    pa, pb = a[pair], b[pair]
    # By pair, then window: an event is a run of consecutive windows of one pair.
    order = np.lexsort((dist, window, pb, pa))
    pa, pb, window, t, dist = pa[order], pb[order], window[order], t[order], dist[order]
    new = np.ones(len(pa), dtype=bool)
    new[1:] = (pa[1:] != pa[:-1]) | (pb[1:] != pb[:-1]) | (window[1:] - window[:-1] > 1)
    event = np.cumsum(new) - 1
    starts = np.flatnonzero(new)
    d_min = np.minimum.reduceat(dist, starts)
    # The first row of each event at its smallest distance.
    is_min = np.flatnonzero(dist == d_min[event])
    _, first = np.unique(event[is_min], return_index=True)
    closest = is_min[first]
    return Collisions(pa[starts], pb[starts], np.minimum.reduceat(t, starts),
                      np.maximum.reduceat(t, starts), t[closest], d_min)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z of the cross product of ``(..., 2)`` vectors."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def point_segment_distance(p: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` to segments ``q0 q1``, broadcast over ``(..., 2)``: ``(...)``."""
    e = q1 - q0
    ee = np.einsum("...i,...i->...", e, e)
    s = np.clip(np.divide(np.einsum("...i,...i->...", p - q0, e), ee,
                          out=np.zeros(np.broadcast_shapes(p.shape, e.shape)[:-1]), where=ee > 0),
                0.0, 1.0)
    gap = p - (q0 + s[..., None] * e)
    return np.hypot(gap[..., 0], gap[..., 1])


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                     ) -> np.ndarray:
    """Distance between segments ``p0 p1`` and ``q0 q1``, broadcast over ``(..., 2)``: ``(...)``."""
    ends = np.minimum(
        np.minimum(point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1)),
        np.minimum(point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1)))
    # Proper crossings: each segment's ends on opposite sides of the other.
    cross = ((_cross(p1 - p0, q0 - p0) * _cross(p1 - p0, q1 - p0) < 0)
             & (_cross(q1 - q0, p0 - q0) * _cross(q1 - q0, p1 - q0) < 0))
    return np.where(cross, 0.0, ends)


@dataclass(frozen=True)
class ObstacleField:
    """Obstacle polygons prepared for clearance tests and push-out distances.

    Attributes
    ----------
    polygons : list of (q, 2) float64
        The obstacles, open.
    boxes : (O, 4) float64
        ``(xmin, ymin, xmax, ymax)`` of each polygon.
    clearance : float
        The distance a character must keep from every obstacle (metres).
    grown : shapely geometry
        The union of the polygons grown by at least ``clearance``: its buffer polygon
        circumscribes the round corners, so every point outside it is clear.
    grown_edges : (G, 2, 2) float64
        The edges of ``grown``'s rings, for ray exits.
    """

    polygons: list
    boxes: np.ndarray
    clearance: float
    grown: object
    grown_edges: np.ndarray

    @classmethod
    def build(cls, points: np.ndarray, offsets: np.ndarray, clearance: float) -> "ObstacleField":
        """From CSR polygons (``Obstacles.points``, ``Obstacles.offsets``)."""
        polygons = [np.asarray(points[offsets[o]:offsets[o + 1]], dtype=np.float64)
                    for o in range(len(offsets) - 1)]
        boxes = np.array([[*p.min(axis=0), *p.max(axis=0)] for p in polygons]).reshape(-1, 4)
        quad = 8
        # Chords of a buffer's round joins cut inside the circle by 1 - cos(pi / (4 quad)).
        grown = shapely.union_all([shapely.buffer(shapely.make_valid(shapely.Polygon(p)),
                                                  clearance / np.cos(np.pi / (4 * quad)),
                                                  quad_segs=quad) for p in polygons])
        rings = [shapely.get_coordinates(ring) for part in shapely.get_parts(grown)
                 for ring in [part.exterior, *part.interiors]]
        edges = np.concatenate([np.stack([r[:-1], r[1:]], axis=1) for r in rings]) if rings \
            else np.zeros((0, 2, 2))
        return cls(polygons, boxes, float(clearance), grown, edges)

    def box_distance(self, p: np.ndarray) -> np.ndarray:
        """Distance of points ``p (k, 2)`` to the nearest obstacle's box, ``(k,)``.

        A lower bound of the distance to the obstacles (0 inside a box), cheap enough
        to rule out the points that no move of a given length brings too near.
        """
        out = np.full(len(p), np.inf)
        for x0, y0, x1, y1 in self.boxes:
            dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0.0)
            dy = np.maximum(np.maximum(y0 - p[:, 1], p[:, 1] - y1), 0.0)
            np.minimum(out, np.hypot(dx, dy), out=out)
        return out

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        """Distance of points ``p (k, 2)`` to the nearest obstacle, negative inside one.

        Returns
        -------
        (k,) float64
            ``inf`` for points farther than the clearance from every obstacle's box.
        """
        out = np.full(len(p), np.inf)
        for poly, (x0, y0, x1, y1) in zip(self.polygons, self.boxes):
            c = self.clearance
            near = np.flatnonzero((p[:, 0] > x0 - c) & (p[:, 0] < x1 + c)
                                  & (p[:, 1] > y0 - c) & (p[:, 1] < y1 + c))
            if len(near) == 0:
                continue
            q = np.take(p, near, axis=0)[:, None, :]
            a, b = poly[None, :, :], np.roll(poly, -1, axis=0)[None, :, :]
            dist = point_segment_distance(q, a, b).min(axis=1)
            # Even-odd rule along +x.
            straddle = (a[..., 1] > q[..., 1]) != (b[..., 1] > q[..., 1])
            with np.errstate(divide="ignore", invalid="ignore"):
                x_cross = a[..., 0] + ((q[..., 1] - a[..., 1]) * (b[..., 0] - a[..., 0])
                                       / (b[..., 1] - a[..., 1]))
            inside = (straddle & (q[..., 0] < x_cross)).sum(axis=1) % 2 == 1
            out[near] = np.minimum(out[near], np.where(inside, -dist, dist))
        return out

    def exit_distance(self, p: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """How far points must move along unit ``direction`` to leave the grown region.

        Parameters
        ----------
        p, direction : (k, 2) float64

        Returns
        -------
        (k,) float64
            0 for points already outside; the first crossing of the grown boundary
            otherwise (from inside, the first crossing is an exit).
        """
        out = np.zeros(len(p))
        inside = np.flatnonzero(shapely.contains_xy(self.grown, p[:, 0], p[:, 1]))
        if len(inside) == 0:
            return out
        q, n = p[inside, None, :], direction[inside, None, :]
        a = self.grown_edges[None, :, 0]
        e = self.grown_edges[None, :, 1] - a
        den = _cross(n, e)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _cross(a - q, e) / den
            s = _cross(a - q, n) / den
        t = np.where((den != 0) & (t > 0) & (s >= 0) & (s <= 1), t, np.inf)
        out[inside] = t.min(axis=1)
        return out
