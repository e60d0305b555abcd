"""The bounds a drag frame is kept in, so that the release keeps what the user saw.

A frame is acceptable (:meth:`FrameBounds.violation` gives None) when

- every boundary edge's length ratio to the rest boundary is in the range, to the
  snapback's own tolerance (a frame it accepts is one the release keeps);
- nothing folds where paths run: no mesh triangle holding enclosed points flips, no
  probed path segment turns back, and with local controls the map's Jacobian stays
  positive where a bump reaches;
- every probed path segment (consecutive enclosed points, all up to ``PROBES``, else an
  even sample) keeps its length ratio to the gesture's start in the range; a step
  shorter than ``SHORT_STEP`` times the median counts as that long;
- no probed enclosed point moves more than ``max_amplification`` times the dragged
  handle's own move.

The paper's snapback bounds only the boundary edges.  Inside, the mean value
coordinates can squash the mesh far more where no path runs (0.11 on zara02 against
0.68 for the paths there), so the paths themselves are what frames are checked on.
:meth:`FrameBounds.cut_back` finds the farthest acceptable frame on the way from the
last shown one.  :func:`landing_summary` turns a release report into a status line.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..scene.model import Cage
from ..solve.cage_terms import AffinePoints
from ..solve.local_controls import LocalControls
from ..solve.snapback import RATIO_TOL, edge_ratios, polygon_edges

#: Default bound: no probed point of a frame moves more than this times the dragged
#: handle's own move.
MAX_AMPLIFICATION = 1.5
#: Most enclosed points probed for the amplification and path bounds (an even sample
#: beyond).
PROBES = 4096
#: Most enclosed points whose triangles the fold bound watches (an even sample beyond).
FOLD_PROBES = 50000
#: Steps shorter than this times the cage's median step are bounded as if that long.
SHORT_STEP = 0.25
#: Bisection steps of the cut back along the way from the last shown frame.
_BISECTIONS = 12


class FrameBounds:
    """What a drag frame of one gesture must keep; see the module docstring.

    Parameters
    ----------
    cage : Cage
    offsets : (N + 1,) int64
        The scene's CSR offsets (paths).
    enclosed : EnclosedUpdate
        The gesture's map of the enclosed points (``take`` gives exact rows).
    values_now : (k, 2) float64
        The enclosed points at the start of the gesture.
    now : (u, 2) float64
        The unknowns at the start (the boundary first).
    mesh : callable
        Unknowns -> the cage's mesh vertices ``(n, 2)``.
    dragged : AffinePoints, h points
        The dragged handles as maps of the unknowns.
    ratio : (2,) float
        The edge-ratio range.  A cage that starts outside it (the range was narrowed
        since its last edit) gets it widened to take it in: a frame the release would
        change is no honest preview, and the drag would be held from the start.
    max_amplification : float
    controls : LocalControls, optional
        The gesture's local controls (their bumps get the Jacobian bound).

    Attributes
    ----------
    ratio : (2,) float
        The range kept, widened as above.
    """

    def __init__(self, cage: Cage, offsets: np.ndarray, enclosed, values_now: np.ndarray,
                 now: np.ndarray, mesh: Callable[[np.ndarray], np.ndarray],
                 dragged: AffinePoints, ratio: tuple[float, float], max_amplification: float,
                 controls: LocalControls | None = None) -> None:
        self.cage, self.now, self._mesh, self._dragged = cage, now, mesh, dragged
        self._dragged_start = dragged(now)
        self.max_amplification = float(max_amplification)
        self._edges = polygon_edges(len(cage.boundary))
        k = len(cage.point_indices)
        self._probes = enclosed.take(np.arange(0, k, -(-k // PROBES)))
        self._probes_now = self._probes(now)
        self._segments, self._segment_now, self._segment_rest = _path_segments(
            cage.point_indices, offsets, enclosed, values_now)
        self._segment_vectors = self._segments(now)
        self._unfolded = self._triangles_with_paths()
        self._jacobian_rows = _bump_jacobians(controls, values_now, cage)
        ratios = edge_ratios(now, cage.boundary, self._edges)
        self.ratio = (min(float(ratio[0]), float(ratios.min())),
                      max(float(ratio[1]), float(ratios.max())))

    def _triangles_with_paths(self) -> np.ndarray:
        """``(t,)`` bool: triangles holding an enclosed point at rest and not folded now.

        Folds count where paths run: the mean value coordinates squash empty corners of
        a concave cage, harmlessly; a triangle folded before the drag (an old file) is
        not held against it.
        """
        cage = self.cage
        k = len(cage.point_indices)
        rest = cage.mvc[::-(-k // FOLD_PROBES)] @ cage.boundary if k else np.zeros((0, 2))
        # Points closer than a tenth of a boundary edge count once (dense paths at
        # 30 fps give thousands a triangle).
        cell = 0.1 * float(np.hypot(*np.diff(cage.boundary, axis=0).T).mean())
        if len(rest) and cell > 0:
            ij = np.floor((rest - rest.min(axis=0)) / cell).astype(np.int64)
            _, first = np.unique(ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1],
                                 return_index=True)
            rest = rest[first]
        return (triangles_holding(cage.vertices, cage.triangles, rest)
                & (signed_areas(cage.current_vertices, cage.triangles) > 0))

    def within(self, ratios: np.ndarray) -> bool:
        """All ``ratios`` in the range, to the snapback's tolerance."""
        return bool(ratios.min(initial=1.0) >= self.ratio[0] * (1 - RATIO_TOL)
                    and ratios.max(initial=1.0) <= self.ratio[1] * (1 + RATIO_TOL))

    def in_range(self, unknowns: np.ndarray) -> bool:
        """Every boundary edge of the unknowns ``(u, 2)`` in range."""
        return self.within(edge_ratios(unknowns, self.cage.boundary, self._edges))

    def violation(self, unknowns: np.ndarray) -> str | None:
        """The first bound the unknowns ``(u, 2)`` break, or None: ``"edge ratio"``,
        ``"fold"``, ``"path stretch"`` or ``"amplification"``."""
        if not self.in_range(unknowns):
            return "edge ratio"
        if (signed_areas(self._mesh(unknowns), self.cage.triangles)[self._unfolded] <= 0).any():
            return "fold"
        segments = self._segments(unknowns)
        if (np.einsum("ij,ij->i", segments, self._segment_vectors) <= 0).any():
            return "fold"
        if self._jacobian_rows is not None:
            change = unknowns - self.now
            gx, gy = self._jacobian_rows[0] @ change, self._jacobian_rows[1] @ change
            if ((1 + gx[:, 0]) * (1 + gy[:, 1]) - gy[:, 0] * gx[:, 1] <= 0).any():
                return "fold"
        # A segment's length may change by as much as the ratio range allows of the
        # length its ratio is taken to (its own, or the floor for very short steps).
        change = (np.hypot(*segments.T) - self._segment_now) / self._segment_rest
        if not self.within(1.0 + change):
            return "path stretch"
        if len(self._dragged_start):
            moved = np.hypot(*(self._dragged(unknowns) - self._dragged_start).T).max()
            probes = np.hypot(*(self._probes(unknowns) - self._probes_now).T).max()
            if probes > self.max_amplification * moved + 1e-9 * (1.0 + moved):
                return "amplification"
        return None

    def cut_back(self, shown: np.ndarray, candidate: np.ndarray
                 ) -> tuple[np.ndarray, str | None]:
        """The farthest unknowns from ``shown`` towards ``candidate`` within the bounds.

        ``shown`` (the last frame, or the cage as it is) is within them; they are checked
        at ``shown + f (candidate - shown)`` by bisection on ``f``.  Returns the unknowns
        and the bound ``candidate`` breaks (None when it breaks none).
        """
        limit = self.violation(candidate)
        if limit is None:
            return candidate, None
        low, high = 0.0, 1.0
        for _ in range(_BISECTIONS):
            mid = 0.5 * (low + high)
            if self.violation(shown + mid * (candidate - shown)) is None:
                low = mid
            else:
                high = mid
        return shown + low * (candidate - shown), limit


def _path_segments(index: np.ndarray, offsets: np.ndarray, enclosed, values_now: np.ndarray
                   ) -> tuple[AffinePoints, np.ndarray, np.ndarray]:
    """Up to ``PROBES`` path segments between consecutive enclosed points (even sample).

    Returns their difference maps, their lengths now and the lengths their ratios are
    taken to: their own, but at least ``SHORT_STEP`` times the median one.  A walker
    standing or shuffling takes steps of a few centimetres, which the padding's blend
    alone can halve (zara02: 2.4 cm steps to 0.4 cm) without any visible change of
    speed; such steps may change by as many metres as a short step may.  Segments of
    length zero are left out.
    """
    owner = np.searchsorted(offsets, index, side="right") - 1
    pairs = np.flatnonzero((index[1:] == index[:-1] + 1) & (owner[1:] == owner[:-1]))
    pairs = pairs[::-(-len(pairs) // PROBES)] if len(pairs) else pairs
    length = np.hypot(*(values_now[pairs + 1] - values_now[pairs]).T)
    pairs, length = pairs[length > 0], length[length > 0]
    floor = SHORT_STEP * float(np.median(length)) if len(length) else 0.0
    return (enclosed.take(pairs + 1) - enclosed.take(pairs), length,
            np.maximum(length, floor))


def _bump_jacobians(controls: LocalControls | None, values_now: np.ndarray, cage: Cage
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """Gradient rows of the map at the enclosed points a bump reaches (up to ``PROBES``):
    a bump may fold the crowd between two controls closer than a mesh triangle, where
    neither the triangles nor a path segment would show it."""
    if controls is None:
        return None
    near = np.flatnonzero(controls.reach(values_now))
    near = near[::-(-len(near) // PROBES)] if len(near) else near
    size = float(np.ptp(cage.current_boundary, axis=0).max())
    return controls.gradient_rows(values_now[near], 1e-5 * size)


def signed_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed areas ``(t,)`` of triangles ``(t, 3)`` over ``vertices (n, 2)``
    (positive counter-clockwise)."""
    a, b, c = vertices[triangles[:, 0]], vertices[triangles[:, 1]], vertices[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))


def triangles_holding(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray,
                      block: int = 32) -> np.ndarray:
    """Which triangles hold at least one of ``points``: ``(t,)`` bool.

    Parameters
    ----------
    vertices : (n, 2) float64
    triangles : (t, 3) int64
    points : (p, 2) float64

    Barycentric tests over blocks of triangles: large numpy products, which let the
    editor's UI thread run while a drag is set up (a spatial index held it 40 ms).
    """
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    ab, ac = b - a, c - a
    det = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    hit = np.zeros(len(triangles), dtype=bool)
    for first in range(0, len(triangles), block):
        s = slice(first, first + block)
        px = points[:, 0, None] - a[None, s, 0]                     # (p, block)
        py = points[:, 1, None] - a[None, s, 1]
        u = (px * ac[None, s, 1] - py * ac[None, s, 0]) / det[None, s]
        v = (py * ab[None, s, 0] - px * ab[None, s, 1]) / det[None, s]
        inside = (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12)
        hit[s] = inside.any(axis=0)
    return hit


_LIMITS = {"edge ratio": "a cage edge at its ratio limit",
           "fold": "the cage would fold over",
           "pins": "the pins pull against the handle",
           "path stretch": "a path stretched to the ratio limit",
           "amplification": "points would outrun the handle",
           "interval ratio": "a cage interval at its ratio limit",
           "time order": "time would stop or run backwards"}


def landing_summary(report: dict) -> str:
    """One status line from a release report (:meth:`EditSession.finish_drag`), the
    most important first (a status bar cuts the end).  Spatial landings are in metres
    (``asked_m``...), temporal ones in seconds (``asked_s``...)."""
    landing = report["landing"]
    unit = "m" if "asked_m" in landing else "s"
    if landing["limit"] is None:
        text = f"drag: landed ({landing['moved_' + unit]:.2f} {unit})"
    else:
        text = (f"drag: held at {landing['fraction']:.0%} of {landing['asked_' + unit]:.2f} "
                f"{unit} ({_LIMITS[landing['limit']]})")
        held = landing["held_by"]
        if held["count"]:
            x, y = held["centroid"]
            text += (f"; {held['count']} points of interactions cut by the cage hold it, "
                     f"around ({x:.1f}, {y:.1f}); relax them to let it go")
    if report.get("model") == "paper":
        text += "; paper drag model"
    if "relaxed_interactions" in report:
        text += (f"; {report['relaxed_interactions']} interactions relaxed, "
                 f"{len(report['relaxed_changed'])} changed")
    return text
