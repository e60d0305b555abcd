"""Polyline curves by arc length, a group's centreline, and the map from one curve to another.

A :class:`Curve` is a polyline with its cumulative arc length and a *normal field*: unit
left normals at the vertices (the bisector of the two segments' normals inside, the
segment's own at the ends), interpolated linearly along each segment and normalised.
A point is then written ``c(s) + d n(s)``: ``s`` the arc length from the curve's start,
``d`` the signed lateral offset (positive to the left of the direction of travel).
:meth:`Curve.place` is that map and :meth:`Curve.project` its exact inverse, so a
point projected onto a curve and placed on the same curve comes back to rounding.
Beyond its ends a curve continues straight along its end segments, with their normals.

Why a normal field rather than the nearest point: the nearest point on a polyline
jumps at its vertices (a wedge outside each corner projects onto the vertex), so
offsets would collapse there; the interpolated normals sweep the plane continuously,
and the map is smooth wherever it does not fold.  It folds where ``|d|`` reaches the
local radius of the normal field (:meth:`Curve.fold_radius`, on the inside of a turn):
:func:`check_fold` refuses that, saying where.

:class:`CurveMap` carries points from a ``source`` curve to a ``target``: ``(s, d)`` on
the source becomes ``target.place(s', d)`` with ``s' = s * L_target / L_source``
(``"proportional"``: the ends meet the ends) or ``s' = s`` (``"length"``: metres kept
along the curve; what lies beyond the target's end continues straight past it).  Each
point keeps its lateral offset, so a walker keeps its lane.

:func:`centreline` fits the curve a group walks along: the principal axis of its
points, the mean lateral position in bins along it, a kernel-weighted local linear
smoothing of those means, resampled evenly.  It is a graph over the axis, so a group
whose path turns back on itself needs its source curve drawn.

Every check raises :class:`CurveError` with one line naming the curve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

#: How a :class:`CurveMap` carries arc length from the source to the target.
MAPPINGS = ("proportional", "length")
#: A lateral offset may reach at most this fraction of the fold radius (the map's
#: Jacobian keeps 1 - FOLD_SAFETY of its value there).
FOLD_SAFETY = 0.95
#: Samples along a curve that seed a projection (its vertices besides).
PROJECTION_SAMPLES = 4096
#: Points projected at a time.
PROJECTION_CHUNK = 8192
#: Vertices the centreline gets at most.
CENTRELINE_POINTS = 400


class CurveError(ValueError):
    """A curve cannot be used as given (one-line message naming it)."""


@dataclass(frozen=True, eq=False)
class Curve:
    """A polyline by arc length, with its normal field (see the module docstring).

    Use :meth:`from_points`, which checks the input; the attributes are derived.

    Attributes
    ----------
    points : (n, 2) float64
        Vertices, n >= 2, no two consecutive ones equal.
    arc : (n,) float64
        Arc length at each vertex, from 0 to :attr:`length`.
    normals : (n, 2) float64
        Unit left normals at the vertices.
    name : str
        What messages call it (``"to"``, ``"from"``).
    """

    points: np.ndarray
    arc: np.ndarray
    normals: np.ndarray
    name: str = "curve"

    @classmethod
    def from_points(cls, points, name: str = "curve", simple: bool = True) -> "Curve":
        """A curve through ``points (n, 2)``; consecutive repeated points are dropped.

        Raises
        ------
        CurveError
            Fewer than 2 distinct points, a NaN or infinite coordinate, zero length,
            or (``simple``) a curve that crosses itself or closes on itself.
        """
        try:
            p = np.array(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise CurveError(f"{name}: must be a list of [x, y] points") from None
        if p.ndim != 2 or p.shape[1] != 2:
            raise CurveError(f"{name}: must be a list of [x, y] points, got shape {p.shape}")
        if len(p) < 2:
            raise CurveError(f"{name}: a curve needs at least 2 points, got {len(p)}")
        if not np.isfinite(p).all():
            raise CurveError(f"{name}: coordinates must be finite (a NaN or infinity at "
                             f"point {int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])})")
        keep = np.r_[True, (np.diff(p, axis=0) != 0).any(axis=1)]
        p = p[keep]
        if len(p) < 2:
            raise CurveError(f"{name}: the curve has zero length (all its points are one)")
        step = np.hypot(*np.diff(p, axis=0).T)
        arc = np.r_[0.0, np.cumsum(step)]
        if not arc[-1] > 0:
            raise CurveError(f"{name}: the curve has zero length")
        if simple:
            _check_simple(p, name)
        return cls(p, arc, _vertex_normals(p), name)

    # -- sizes and the normal field -------------------------------------------------
    @property
    def length(self) -> float:
        return float(self.arc[-1])

    @property
    def segment_lengths(self) -> np.ndarray:
        """``(n - 1,)`` metres."""
        return np.diff(self.arc)

    def _segment(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment index ``(k,)`` and parameter ``t (k,)`` of arc lengths ``s``: t in
        [0, 1] inside, below 0 before the start and above 1 past the end."""
        i = np.clip(np.searchsorted(self.arc, s, side="right") - 1, 0, len(self.arc) - 2)
        t = (s - self.arc[i]) / self.segment_lengths[i]
        return i, t

    def frame(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``c(s)`` and unit normals ``n(s)``, each ``(k, 2)``, at arc lengths
        ``s (k,)`` (beyond the ends: the straight continuation, the end normal)."""
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        i, t = self._segment(s)
        a, b = self.points[i], self.points[i + 1]
        position = a + t[:, None] * (b - a)
        inside = np.clip(t, 0.0, 1.0)[:, None]
        normal = self.normals[i] + inside * (self.normals[i + 1] - self.normals[i])
        return position, normal / np.hypot(*normal.T)[:, None]

    def at(self, s) -> np.ndarray:
        """Positions ``(k, 2)`` at arc lengths ``s (k,)``."""
        return self.frame(s)[0]

    def tangents(self, s) -> np.ndarray:
        """Unit tangents ``(k, 2)`` of the normal field at arc lengths ``s (k,)``: the
        normals turned by -90 degrees."""
        n = self.frame(s)[1]
        return np.stack([n[:, 1], -n[:, 0]], axis=1)

    def place(self, s, d) -> np.ndarray:
        """``c(s) + d n(s)``: ``(k, 2)`` for arc lengths ``s (k,)`` and offsets ``d (k,)``."""
        position, normal = self.frame(s)
        return position + np.asarray(d, dtype=np.float64).reshape(-1, 1) * normal

    def turning(self) -> np.ndarray:
        """Signed angle ``(n - 1,)`` the normal field turns through along each segment
        (radians, counter-clockwise positive: a left turn)."""
        a, b = self.normals[:-1], self.normals[1:]
        return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))

    def fold_radius(self) -> np.ndarray:
        """The lateral distance ``(n - 1,)`` at which the map folds over each segment,
        signed: positive for a fold on the left (a left turn), ``inf`` for none.

        Over a segment of length ``l`` whose end normals are ``phi`` apart, the
        normalised interpolation turns at most ``2 tan(phi / 2) / l`` per metre (at the
        middle) and leans at most ``beta`` (half the larger vertex turn) off the
        segment's normal, so ``c + d n`` keeps a positive Jacobian while
        ``|d| < l cos(beta) / (2 tan(|phi| / 2))`` on the inside of the turn.
        """
        phi = self.turning()
        seg = self.segment_lengths
        direction = np.diff(self.points, axis=0) / seg[:, None]
        seg_normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        lean = np.maximum(_angle(self.normals[:-1], seg_normal), _angle(self.normals[1:], seg_normal))
        rate = 2.0 * np.tan(np.abs(phi) / 2.0)
        with np.errstate(divide="ignore"):
            radius = np.where(rate > 0, seg * np.cos(lean) / np.where(rate > 0, rate, 1.0), np.inf)
        return np.where(phi >= 0, radius, -radius)

    # -- projection ------------------------------------------------------------------
    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Arc length ``s (k,)`` and signed offset ``d (k,)`` of ``points (k, 2)``: the
        inverse of :meth:`place` (``place(*project(p)) == p`` to rounding).

        Points beyond the ends get ``s < 0`` or ``s > length``.  Each point takes the
        solution nearest the curve among the segments around its nearest point.

        Raises
        ------
        CurveError
            A point lies past the fold radius on the inside of a turn, where no
            offset along the normal field reaches it (the curve turns too tightly for
            the points around it).
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(p).all():
            raise CurveError(f"{self.name}: cannot project non-finite points")
        n_seg = len(self.points) - 1
        if len(p) == 0:
            return np.zeros(0), np.zeros(0)
        # The segment of each point's nearest sample of the curve (samples at most
        # length / PROJECTION_SAMPLES apart, every vertex one), then its neighbours.
        seg_len = self.segment_lengths
        pieces = np.maximum(np.ceil(seg_len * PROJECTION_SAMPLES / self.length), 1).astype(np.int64)
        owner = np.repeat(np.arange(n_seg), pieces)
        within = (np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[owner]
        samples = np.vstack([self.points[owner] + within[:, None] * np.diff(self.points, axis=0)[owner],
                             self.points[-1:]])
        _, nearest = cKDTree(samples).query(p)
        seed = np.r_[owner, n_seg - 1][nearest]
        best_s = np.full(len(p), np.nan)
        best_d = np.full(len(p), np.inf)
        for lo in range(0, len(p), PROJECTION_CHUNK):      # temporaries that stay in cache
            block = slice(lo, lo + PROJECTION_CHUNK)
            for shift in range(-2, 3):
                self._try_segments(p[block], np.clip(seed[block] + shift, 0, n_seg - 1),
                                   best_s[block], best_d[block])
        missing = np.flatnonzero(np.isnan(best_s))
        if len(missing):
            # Rare: no nearby segment's normals reach the point; try every segment.
            rest_s, rest_d = best_s[missing], best_d[missing]
            for i in range(n_seg):
                self._try_segments(p[missing], np.full(len(missing), i), rest_s, rest_d)
            best_s[missing], best_d[missing] = rest_s, rest_d
        if np.isnan(best_s).any():
            k = int(np.flatnonzero(np.isnan(best_s))[0])
            raise CurveError(f"{self.name}: turns too tightly for the points around it: no "
                             f"normal of the curve reaches ({p[k, 0]:.2f}, {p[k, 1]:.2f})")
        return best_s, best_d

    def _try_segments(self, p: np.ndarray, seg: np.ndarray, best_s: np.ndarray,
                      best_d: np.ndarray) -> None:
        """Solve ``p = c(s) + d n(s)`` on segment ``seg[j]`` for each point ``p[j]`` (and
        on the straight continuation beyond an end segment); keep the solution in
        ``best_s``, ``best_d`` (in place) where it is valid and nearer the curve."""
        a, e = self.points[seg], self.points[seg + 1] - self.points[seg]
        na, nb = self.normals[seg], self.normals[seg + 1]
        dn = nb - na
        q = p - a
        seg_len = np.hypot(*e.T)
        # Within the segment: cross(q - t e, na + t dn) = 0, i.e. A t^2 + B t + C = 0.
        A = -_cross(e, dn)
        B = _cross(q, dn) - _cross(e, na)
        C = _cross(q, na)
        disc = B * B - 4 * A * C
        root = np.sqrt(np.maximum(disc, 0.0))
        # The root that stays finite as A -> 0 (B is about -|e|): t = 2C / (-B + root).
        den = -B + np.where(B <= 0, root, -root)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(den != 0, 2 * C / den, np.nan)
        # A hair's overlap with the neighbours (and the continuations), so that no
        # point on a vertex's normal falls between two segments by rounding.
        ok = (disc >= 0) & (t >= -1e-12) & (t <= 1 + 1e-12)
        t = np.where(ok, np.clip(t, 0.0, 1.0), 0.0)
        m = na + t[:, None] * dn
        m_len = np.maximum(np.hypot(*m.T), 1e-300)
        normal = m / m_len[:, None]
        d = ((q - t[:, None] * e) * normal).sum(axis=1)
        # On the right sheet only: the map's Jacobian cross(e + d n', n) is positive.
        rate = _cross(na, nb) / m_len ** 2          # d(angle of n) / dt
        ok &= _cross(e, normal) - d * rate > 0
        self._keep(ok, self.arc[seg] + t * seg_len, d, best_s, best_d)
        # Beyond an end: p = a + t e + d n_end with n_end perpendicular to e.
        t_line = (q * e).sum(axis=1) / seg_len ** 2
        for mask, fixed in (((seg == 0) & (t_line <= 0), na),
                            ((seg == len(self.points) - 2) & (t_line >= 1), nb)):
            if mask.any():
                d_line = ((q - t_line[:, None] * e) * fixed).sum(axis=1)
                self._keep(mask, self.arc[seg] + t_line * seg_len, d_line, best_s, best_d)

    @staticmethod
    def _keep(ok, s, d, best_s, best_d) -> None:
        better = ok & (np.abs(d) < np.abs(best_d))
        best_s[better] = s[better]
        best_d[better] = d[better]

    # -- derived curves ----------------------------------------------------------------
    def resampled(self, spacing: float) -> "Curve":
        """The curve through points every ``spacing`` metres along it (ends kept)."""
        if not (np.isfinite(spacing) and spacing > 0):
            raise CurveError(f"{self.name}: spacing must be a distance > 0, got {spacing!r}")
        n = max(int(np.ceil(self.length / spacing)), 1) + 1
        return Curve.from_points(self.at(np.linspace(0.0, self.length, n)), self.name,
                                 simple=False)

    def smoothed(self, length: float) -> "Curve":
        """The curve smoothed by a Gaussian of ``length`` metres (standard deviation)
        along its arc, its ends kept in place; ``length == 0``: the curve itself.

        The curve is resampled every ``length / 8`` metres first and reflected through
        its end points, so straight ends stay straight and the ends do not shrink in.
        """
        if not (np.isfinite(length) and length >= 0):
            raise CurveError(f"{self.name}: smoothing must be a length >= 0, got {length!r}")
        if length == 0:
            return self
        spacing = min(length / 8.0, self.length / 16.0)
        even = self.resampled(spacing).points
        sigma = length / spacing
        pad = min(int(np.ceil(4 * sigma)), len(even) - 1)
        padded = np.vstack([2 * even[0] - even[pad:0:-1], even,
                            2 * even[-1] - even[-2:-pad - 2:-1]])
        smooth = gaussian_filter1d(padded, sigma, axis=0, mode="nearest")[pad:pad + len(even)]
        smooth[0], smooth[-1] = even[0], even[-1]
        return Curve.from_points(smooth, self.name)


@dataclass(frozen=True, eq=False)
class CurveMap:
    """Points carried from ``source`` to ``target`` by arc length, keeping their offsets.

    Attributes
    ----------
    source, target : Curve
    mapping : {"proportional", "length"}
        ``s' = s * target.length / source.length`` or ``s' = s``.
    """

    source: Curve
    target: Curve
    mapping: str = "proportional"

    def __post_init__(self) -> None:
        if self.mapping not in MAPPINGS:
            raise CurveError(f"mapping: must be one of {', '.join(MAPPINGS)}, "
                             f"got {self.mapping!r}")

    @property
    def scale(self) -> float:
        """``ds' / ds``."""
        return self.target.length / self.source.length if self.mapping == "proportional" else 1.0

    def stations(self, points) -> tuple[np.ndarray, np.ndarray]:
        """``(s', d)``, each ``(k,)``: where along the target and how far to its left
        ``points (k, 2)`` go."""
        s, d = self.source.project(points)
        return s * self.scale, d

    def __call__(self, points) -> np.ndarray:
        """``points (k, 2)`` carried onto the target, ``(k, 2)``."""
        return self.target.place(*self.stations(points))


def check_fold(curve: Curve, s, d, what: str = "the group") -> None:
    """Refuse points at ``(s, d)`` (each ``(k,)``) that reach the fold radius of ``curve``.

    Raises
    ------
    CurveError
        ``"to: turns too tightly for the group at 12.3 m along it (radius 1.20 m there;
        the group reaches 1.60 m to its left)"`` for the first such place.
    """
    s = np.asarray(s, dtype=np.float64).reshape(-1)
    d = np.asarray(d, dtype=np.float64).reshape(-1)
    if not len(s):
        return
    radius = curve.fold_radius()
    seg, t = curve._segment(s)
    inside = (t >= 0) & (t <= 1)
    r = radius[seg]
    # The fold is on the side the radius's sign says; the other side never folds.
    reach = np.where(r > 0, d, -d)
    bad = inside & (reach >= FOLD_SAFETY * np.abs(r))
    if bad.any():
        k = np.flatnonzero(bad)
        worst = k[np.argmax(reach[k] / np.abs(r[k]))]
        side = "left" if d[worst] > 0 else "right"
        i = seg[worst]
        # Everything of the group on that segment and that side, for the message.
        same = inside & (seg == i) & (np.sign(d) == np.sign(d[worst]))
        raise CurveError(
            f"{curve.name}: turns too tightly for {what} at {s[worst]:.1f} m along it "
            f"(radius {abs(r[worst]):.2f} m there; {what} reaches "
            f"{np.abs(d[same]).max():.2f} m to its {side})")


def centreline(points, heading=None, bin_width: float | None = None,
               smooth: float | None = None, name: str = "from") -> Curve:
    """A smooth curve through the mean position of ``points (k, 2)`` along their main axis.

    Parameters
    ----------
    points : (k, 2) float64
        At least 2 distinct finite points (a group's enclosed path points).
    heading : (2,) float64, optional
        The group's direction of travel: the curve runs the way it points (its start
        at the rear).  Without it the curve runs towards +x (+y if the axis is
        vertical).
    bin_width : float, optional
        Metres along the axis per bin of means; default 1 m, at least 1/200 and at
        most 1/4 of the points' extent along it.
    smooth : float, optional
        Metres: the standard deviation of the kernel smoothing the means; default the
        larger of two bins and twice the points' lateral standard deviation, so that
        the curve follows the group's path rather than its walkers' sway.
    name : str
        What messages call the curve.

    Returns
    -------
    Curve
        From the points' first extent along the axis to their last, every half bin.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise CurveError(f"{name}: a centreline needs at least 2 points, got {len(p)}")
    if not np.isfinite(p).all():
        raise CurveError(f"{name}: the points must be finite")
    centre = p.mean(axis=0)
    x = p - centre
    values, vectors = np.linalg.eigh(x.T @ x)
    axis = vectors[:, 1]
    if heading is not None and np.dot(axis, heading) != 0:
        axis = axis * np.sign(np.dot(axis, heading))
    elif axis[0] < 0 or (axis[0] == 0 and axis[1] < 0):
        axis = -axis
    normal = np.array([-axis[1], axis[0]])
    u, v = x @ axis, x @ normal
    lo, hi = float(u.min()), float(u.max())
    extent = hi - lo
    if not extent > 1e-9 * max(1.0, float(np.abs(p).max())):
        raise CurveError(f"{name}: the points do not spread along any direction")
    width = 1.0 if bin_width is None else float(bin_width)
    if not (np.isfinite(width) and width > 0):
        raise CurveError(f"{name}: bin_width must be a distance > 0, got {bin_width!r}")
    width = min(max(width, extent / 200.0), extent / 4.0)
    n_bins = int(np.ceil(extent / width))
    b = np.minimum(((u - lo) / width).astype(np.int64), n_bins - 1)
    count = np.bincount(b, minlength=n_bins).astype(np.float64)
    full = count > 0
    mean_u = np.bincount(b, u, n_bins)[full] / count[full]
    mean_v = np.bincount(b, v, n_bins)[full] / count[full]
    weight = count[full]
    sigma = max(2 * width, 2 * float(v.std())) if smooth is None else float(smooth)
    if not (np.isfinite(sigma) and sigma > 0):
        raise CurveError(f"{name}: smooth must be a distance > 0, got {smooth!r}")
    n_out = min(max(int(np.ceil(2 * extent / width)) + 1, 3), CENTRELINE_POINTS)
    grid = np.linspace(lo, hi, n_out)
    lateral = _local_linear(grid, mean_u, mean_v, weight, sigma)
    return Curve.from_points(centre + grid[:, None] * axis + lateral[:, None] * normal, name)


def _local_linear(x: np.ndarray, xb: np.ndarray, yb: np.ndarray, wb: np.ndarray,
                  sigma: float) -> np.ndarray:
    """Kernel-weighted local linear regression of ``yb`` on ``xb`` (weights ``wb``, a
    Gaussian of ``sigma``) at ``x (q,)``: unbiased for a straight trend, at the ends too."""
    dx = xb[None, :] - x[:, None]
    w = wb[None, :] * np.exp(-0.5 * (dx / sigma) ** 2)
    s0, s1, s2 = w.sum(1), (w * dx).sum(1), (w * dx * dx).sum(1)
    t0, t1 = (w * yb).sum(1), (w * dx * yb).sum(1)
    det = s0 * s2 - s1 * s1
    flat = det <= 1e-12 * np.maximum(s0 * s2, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        linear = (s2 * t0 - s1 * t1) / det
    return np.where(flat, t0 / np.maximum(s0, 1e-300), linear)


def _vertex_normals(p: np.ndarray) -> np.ndarray:
    """Unit left normals ``(n, 2)`` at the vertices of the polyline ``p (n, 2)``."""
    step = np.diff(p, axis=0)
    direction = step / np.hypot(*step.T)[:, None]
    seg = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    normals = np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    length = np.hypot(*normals.T)
    # A full reversal has no bisector; such a curve overlaps itself and is refused
    # when simple, and folds at once otherwise.  Keep the incoming normal.
    flat = length < 1e-12
    normals[flat] = np.vstack([seg[:1], seg[:-1], seg[-1:]])[flat]
    return normals / np.hypot(*normals.T)[:, None]


def _check_simple(p: np.ndarray, name: str) -> None:
    """Refuse a polyline that crosses, touches or closes on itself, saying where."""
    n = len(p) - 1
    segments = shapely.linestrings(np.stack([p[:-1], p[1:]], axis=1))
    tree = shapely.STRtree(segments)
    a, b = tree.query(segments, predicate="intersects")
    # Segments further apart than neighbours must not meet (the first and last of a
    # closed curve meet at its ends: it closes on itself).
    pairs = b > a + 1
    # Adjacent segments meet at their shared vertex only, unless one folds back.
    adjacent = b == a + 1
    if adjacent.any():
        i = a[adjacent]
        back = _cross(p[i + 1] - p[i], p[i + 2] - p[i + 1]) == 0
        back &= ((p[i + 1] - p[i]) * (p[i + 2] - p[i + 1])).sum(axis=1) < 0
        pairs[np.flatnonzero(adjacent)[back]] = True
    if pairs.any():
        k = np.flatnonzero(pairs)[0]
        where = shapely.intersection(segments[a[k]], segments[b[k]])
        x, y = shapely.get_coordinates(where)[0] if not where.is_empty else p[a[k] + 1]
        what = "closes on itself" if np.all(p[0] == p[-1]) and (a[k], b[k]) == (0, n - 1) \
            else "crosses itself"
        raise CurveError(f"{name}: the curve {what} near ({x:.2f}, {y:.2f})")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unsigned angle ``(k,)`` between unit vectors ``a, b (k, 2)``."""
    return np.abs(np.arctan2(_cross(a, b), (a * b).sum(axis=1)))
