"""``follow``: a spatial cage's group walks along a curve (issue 17).

Every enclosed point is written ``(s, d)`` against the source curve (``from``, default
the group's centreline, :func:`group_centreline`): arc length along it and signed
lateral offset.  It goes to ``to.place(s', d)`` with ``s'`` by arc length, proportional
(``s' = s L_to / L_from``) or in metres (``"length"``, the group continuing straight past
the end of ``to``), and is blended by the cage's padding as a drag blends: each walker
keeps its lateral place and characters wholly inside move exactly
(:mod:`crowdcage_app.geometry.curves`).  The cage's mesh takes the same map: its
boundary is refined first where the curve bends an edge by more than a tenth of the
cage's margin (the rest shape gains the same vertices), so the group stays inside it.

With ``keep_speed`` the enclosed frames are retimed so that each walker's speed along
its new path is its old speed: every time step is scaled by the ratio of its segment's
new length to its old one, accumulated from the first enclosed frame of each run, and
blended by the padding like the points (:func:`kept_speed_times`).

Refused in one line, the scene and the history unchanged: a temporal cage; a curve with
fewer than 2 points, a NaN, zero length or a crossing; a curve that turns too tightly
for the group's width (the map would fold); a mapped cage whose boundary edges leave
the session's edge-ratio range or whose mesh would turn over or overlap itself (said
where, in metres along ``to``); time that would stop increasing on a track.

Why the map and not the issue's hard handles on an ARAP cage (handles sampled along the
centreline, each dragged to its place on ``to``, through :class:`SpatialGesture` and its
release): the map puts every walker on its lane by construction (1e-4 m here, the
polyline's own chords), where the drag's mean value interpolation between the handles
left them up to 0.15 m off (0.30 m with handles every 5 m instead of 2.5 m) on the
tests' block bent onto a quarter circle of 40 m, and 0.19 m off on the zara01 S with
the cage pressed to the edge-ratio limits (0.50-2.00, against 0.71-1.34 for the map).
Spacing and speeds came out alike (README, "Follow a drawn path").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from ...geometry.cage_outline import triangulate
from ...geometry.curves import (MAPPINGS, Curve, CurveError, CurveMap, centreline,
                                check_fold)
from ...geometry.mvc import mean_value_coordinates
from ...geometry.placement import RetimeError, blended, check_increasing
from ...scene.limits import COORDINATE_LIMIT, MAX_VERTICES, TIME_LIMIT
from ...scene.model import Cage, Scene
from ...solve.snapback import RATIO_TOL, edge_ratios, polygon_edges
from ..commands import ChangeFrames
from ..handles import EditError
from ..registry import Field, OpSpec, register
from .cages import CAGE
from .variation import retime_message

#: A boundary edge is split where the map bends it off its chord by more than this
#: fraction of the cage's margin.
REFINE = 0.1
#: Rounds of edge splitting at most (each halves the edges that still bend).
REFINE_ROUNDS = 8
#: Largest smoothing of the drawn curves, metres.
SMOOTH = (0.0, 1000.0)


@dataclass(frozen=True, eq=False)
class FollowPlan:
    """A follow computed and not applied (what the editor previews and commits).

    Attributes
    ----------
    index : (k,) int64
        The cage's enclosed points.
    points : (k, 2) float64
        Their new positions.
    times : (k,) float64 or None
        Their new times (``keep_speed``), else None (times unchanged).
    cage : Cage
        The cage with its mesh mapped (refined where the curve needed it).
    curves : CurveMap
        The source and target curves, as used.
    report : dict
        The op's result: ``from_length_m``, ``to_length_m``, ``mapping``, ``scale``
        (ds'/ds), ``edge_ratio_range`` of the mapped boundary, ``refined`` (boundary
        vertices added), ``lateral_m`` (the group's largest offset from the curve) and
        ``retimed_s`` (the largest change of a frame's time, 0 without keep_speed).
    """

    index: np.ndarray
    points: np.ndarray
    times: np.ndarray | None
    cage: Cage
    curves: CurveMap
    report: dict[str, Any]


def group_centreline(scene: Scene, cage: Cage) -> Curve:
    """The default ``from``: the centreline of the cage's enclosed points, running the
    way the group walks (the sum of every run's first-to-last displacement)."""
    index = cage.point_indices
    points = scene.points[index]
    first, last = _runs(scene.offsets, index)
    heading = (points[last] - points[first]).sum(axis=0)
    try:
        return centreline(points, heading if np.any(heading) else None, name="centreline")
    except CurveError as exc:
        raise EditError(f"follow: {exc}; draw 'from'") from None


def plan_follow(session, cage_id: str, target, source=None, keep_speed: bool = True,
                mapping: str = "proportional", smooth: float = 0.0) -> FollowPlan:
    """The follow of cage ``cage_id`` onto the curve ``target (q, 2)``, not applied.

    ``source (r, 2)``: the curve the group follows now (default its centreline);
    ``smooth``: metres of Gaussian smoothing of the drawn curves (0: as given).
    Raises :class:`EditError` (one line) for anything the module docstring refuses.
    """
    scene, cage = session.scene, session.cage(cage_id)
    if cage.space != "spatial":
        raise EditError(f"follow: cage {cage_id!r} is temporal: follow moves points in space "
                        f"(convert it to a spatial cage first)")
    if mapping not in MAPPINGS:
        raise EditError(f"follow: mapping must be one of {', '.join(MAPPINGS)}, got {mapping!r}")
    try:
        to = Curve.from_points(target, "to").smoothed(smooth)
        start = (group_centreline(scene, cage) if source is None
                 else Curve.from_points(source, "from").smoothed(smooth))
    except CurveError as exc:
        raise EditError(f"follow: {exc}") from None
    curves = CurveMap(start, to, mapping)
    index = cage.point_indices
    before = scene.points[index]
    try:
        s, d = start.project(before)
        check_fold(start, s, d)
    except CurveError as exc:
        hint = "; draw 'from'" if source is None else ""
        raise EditError(f"follow: {exc}{hint}") from None
    s = s * curves.scale
    try:
        check_fold(to, s, d)
    except CurveError as exc:
        raise EditError(f"follow: {exc}") from None
    points = blended(before, to.place(s, d), cage.padding)
    if not (np.abs(points) <= COORDINATE_LIMIT).all():
        raise EditError(f"follow: the points would leave +-{COORDINATE_LIMIT:g} m")
    moved, refined, ratios = _mapped_cage(cage, curves, session.params.edge_ratio)
    times = None
    if keep_speed:
        times = kept_speed_times(scene, index, cage.padding, points)
    report = {"from_length_m": start.length, "to_length_m": to.length, "mapping": mapping,
              "scale": curves.scale, "edge_ratio_range": [float(ratios.min()), float(ratios.max())],
              "refined": refined, "lateral_m": float(np.abs(d).max(initial=0.0)),
              "retimed_s": 0.0 if times is None else float(np.abs(times - scene.times[index])
                                                            .max(initial=0.0))}
    return FollowPlan(index, points, times, moved, curves, report)


def prepare_follow(session, cage_id: str, target, source=None, keep_speed: bool = True,
                   mapping: str = "proportional", smooth: float = 0.0):
    """The ``follow`` op computed and not applied (a ``Prepared``; see :func:`plan_follow`)."""
    from ..session import Prepared

    revision = session.scene.revision
    plan = plan_follow(session, cage_id, target, source, keep_speed, mapping, smooth)
    values = {"points": plan.points}
    if plan.times is not None:
        values["times"] = plan.times
    scene = session.scene
    after = [plan.cage if c.id == cage_id else c for c in scene.cages]
    return Prepared(ChangeFrames("follow", plan.index, values, (scene.cages, after)),
                    plan.report, revision)


def kept_speed_times(scene: Scene, index: np.ndarray, gamma: np.ndarray,
                     points: np.ndarray) -> np.ndarray:
    """New times ``(k,)`` of the enclosed frames ``index (k,)`` moved to ``points (k, 2)``
    that keep every walker's speed: each step ``dt * new length / old length`` (a step
    that did not move keeps its ``dt``), summed from the first enclosed frame of each
    run, then blended with the old times by the padding ``gamma (k,)``.

    Raises :class:`EditError` naming the track if time would stop increasing on it.
    """
    old_times = scene.times[index]
    old = np.hypot(*np.diff(scene.points[index], axis=0).T)
    new = np.hypot(*np.diff(points, axis=0).T)
    dt = np.diff(old_times)
    ratio = np.divide(new, old, out=np.ones_like(old), where=old > 0)
    step = dt * ratio
    first, _ = _runs(scene.offsets, index)
    starts = np.zeros(len(index), dtype=bool)
    starts[first] = True
    step[starts[1:]] = 0.0                        # no step between runs
    total = np.r_[0.0, np.cumsum(step)]
    run = np.cumsum(starts) - 1
    kept = old_times[first][run] + (total - total[first][run])
    times = blended(old_times, kept, gamma)
    after = scene.times.copy()
    after[index] = times
    try:
        check_increasing(after, scene.offsets)
    except RetimeError as exc:
        raise EditError(f"follow: keep_speed: {retime_message(scene, exc)}; try keep_speed "
                        f"false or a deeper padding") from None
    if not (np.abs(times) <= TIME_LIMIT).all():
        raise EditError(f"follow: keep_speed: the times would leave +-{TIME_LIMIT:g} s")
    return times


# -- the cage's mesh ---------------------------------------------------------------------

def _mapped_cage(cage: Cage, curves: CurveMap, ratio: tuple[float, float]
                 ) -> tuple[Cage, int, np.ndarray]:
    """The cage with its mesh carried by ``curves`` (refined first where they bend its
    edges), the boundary vertices added, and the mapped boundary's edge ratios."""
    refined = _refined(cage, curves)
    added = len(refined.boundary) - len(cage.boundary)
    mesh = refined.current_vertices
    try:
        s, d = curves.stations(mesh)
    except CurveError as exc:
        raise EditError(f"follow: {exc} (the cage's margin)") from None
    mapped = curves.target.place(s, d)
    m = len(refined.boundary)
    where = _where(curves.target)
    ratios = edge_ratios(mapped[:m], refined.boundary, polygon_edges(m))
    # As a drag does: a cage already outside the range may stay as far out as it is.
    now = edge_ratios(mesh[:m], refined.boundary, polygon_edges(m))
    lo, hi = min(ratio[0], float(now.min())), max(ratio[1], float(now.max()))
    out = (ratios < lo * (1 - RATIO_TOL)) | (ratios > hi * (1 + RATIO_TOL))
    if out.any():
        worst = int(np.argmax(np.where(out, np.abs(np.log(ratios)), -np.inf)))
        how = "stretch" if ratios[worst] > 1 else "shrink"
        ends = [worst, (worst + 1) % m]
        raise EditError(f"follow: the cage's boundary would {how} to {ratios[worst]:.2f}x its "
                        f"rest length {where(float(np.mean(s[ends])))} (edge ratio range "
                        f"{lo:g}-{hi:g}); draw a gentler curve there"
                        + (" or use mapping 'length'" if curves.mapping == "proportional"
                           and not 0.9 <= curves.scale <= 1.1 else ""))
    tri = refined.triangles
    flipped = (_areas(mapped, tri) <= 0) & (_areas(mesh, tri) > 0)
    if flipped.any():
        k = int(np.flatnonzero(flipped)[0])
        raise EditError(f"follow: the cage's mesh would turn over "
                        f"{where(float(np.mean(s[tri[k]])))}; draw a gentler curve there")
    if not shapely.LinearRing(mapped[:m]).is_simple:
        first, second = (where(float(np.mean(s[[i, (i + 1) % m]]))) for i in _crossing(mapped[:m]))
        raise EditError(f"follow: the cage would overlap itself: 'to' comes back within the "
                        f"group's reach ({first} meets {second}); draw its legs further apart")
    if not (np.abs(mapped) <= COORDINATE_LIMIT).all():
        raise EditError(f"follow: the cage would leave +-{COORDINATE_LIMIT:g} m")
    return dataclasses.replace(refined, deformed=mapped), added, ratios


def _refined(cage: Cage, curves: CurveMap) -> Cage:
    """``cage`` with its boundary edges split at their midpoints (in the rest shape and
    as it is now) until the map bends none of them off its chord by more than
    ``REFINE`` times the margin; the cage itself when none needs it.

    The rest mesh is made anew (at the old mesh's triangle size) and its interior
    vertices are placed where the cage's piecewise linear map now takes them.
    """
    m = len(cage.boundary)
    rest, now = cage.boundary, cage.current_boundary
    tol = REFINE * float(cage.params.get("margin", 1.0))
    for _ in range(REFINE_ROUNDS):
        mid = 0.5 * (now + np.roll(now, -1, axis=0))
        try:
            ends, middle = curves(now), curves(mid)
        except CurveError:
            break                  # the mesh's own map reports it
        bend = np.hypot(*(middle - 0.5 * (ends + np.roll(ends, -1, axis=0))).T)
        split = bend > tol
        room = MAX_VERTICES[1] - len(rest)
        if not split.any() or room <= 0:
            break
        if split.sum() > room:
            split[np.argsort(-bend)[room:]] = False
        rest, now = _split(rest, split), _split(now, split)
    if len(rest) == m:
        return cage
    edge = np.hypot(*(np.roll(cage.boundary, -1, axis=0) - cage.boundary).T).mean()
    vertices, triangles = triangulate(rest, max_area=np.sqrt(3) / 4 * edge ** 2)
    n = len(rest)
    mesh = np.vstack([now, _piecewise_linear(cage, vertices[n:])])
    points = cage.rest if len(cage.rest) else cage.mvc @ cage.boundary
    return dataclasses.replace(cage, boundary=rest, vertices=vertices, triangles=triangles,
                               mvc=mean_value_coordinates(points, rest), deformed=mesh)


def _split(ring: np.ndarray, split: np.ndarray) -> np.ndarray:
    """``ring (m, 2)`` with the midpoints of edges ``split (m,)`` inserted after their
    first vertex."""
    mid = 0.5 * (ring + np.roll(ring, -1, axis=0))
    out = np.empty((len(ring) + int(split.sum()), 2))
    at = np.arange(len(ring)) + np.r_[0, np.cumsum(split)[:-1]]
    out[at] = ring
    out[at[split] + 1] = mid[split]
    return out


def _piecewise_linear(cage: Cage, points: np.ndarray) -> np.ndarray:
    """Where the cage's mesh, as it is now, takes rest locations ``points (q, 2)``
    (barycentric in the rest triangle holding each; the nearest one at the edge)."""
    if not len(cage.deformed) or not len(points):
        return points.copy()
    tri = cage.triangles
    a, b, c = (cage.vertices[tri[:, j]] for j in range(3))
    out = np.empty_like(points)
    for lo in range(0, len(points), 512):
        p = points[lo:lo + 512, None, :]
        area = _cross2(b - a, c - a)
        l1 = _cross2(c - b, p - b) / area
        l2 = _cross2(a - c, p - c) / area
        l3 = 1.0 - l1 - l2
        weights = np.stack([l1, l2, l3], axis=-1)
        best = np.argmax(weights.min(axis=-1), axis=1)
        w = weights[np.arange(len(best)), best]
        corners = cage.deformed[tri[best]]
        out[lo:lo + 512] = np.einsum("qj,qjk->qk", w, corners)
    return out


def _crossing(ring: np.ndarray) -> tuple[int, int]:
    """Two edges of ``ring (m, 2)`` that cross (edge ``i`` runs from vertex ``i``)."""
    m = len(ring)
    edges = shapely.linestrings(np.stack([ring, np.roll(ring, -1, axis=0)], axis=1))
    a, b = shapely.STRtree(edges).query(edges, predicate="intersects")
    apart = (b > a + 1) & ~((a == 0) & (b == m - 1))
    if not apart.any():          # only a vertex touching: is_simple saw it, report it
        return 0, 0
    k = int(np.flatnonzero(apart)[0])
    return int(a[k]), int(b[k])


def _where(curve: Curve):
    """``where(s)``: ``"12.3 m along 'to'"``, or before its start / past its end."""
    def where(s: float) -> str:
        if s < 0:
            return f"{-s:.1f} m before the start of '{curve.name}'"
        if s > curve.length:
            return f"{s - curve.length:.1f} m past the end of '{curve.name}'"
        return f"{s:.1f} m along '{curve.name}'"
    return where


def _areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    a, b, c = (points[triangles[:, j]] for j in range(3))
    return _cross2(b - a, c - a)


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _runs(offsets: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions in ``index`` of the first and last frame of each run (consecutive
    enclosed frames of one character)."""
    if not len(index):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    char = np.searchsorted(offsets, index, side="right") - 1
    new = np.r_[True, (np.diff(index) != 1) | (np.diff(char) != 0)]
    first = np.flatnonzero(new)
    return first, np.r_[first[1:] - 1, len(index) - 1]


def _summary(report: dict[str, Any]) -> str:
    lo, hi = report["edge_ratio_range"]
    retimed = f", retimed up to {report['retimed_s']:.2f} s" if report["retimed_s"] else ""
    return (f"followed {report['to_length_m']:.1f} m ({report['mapping']}), cage edges "
            f"{lo:.2f}-{hi:.2f}x{retimed}")


register(OpSpec(
    "follow",
    (CAGE,
     Field("to", "points", required=True, keyword="target", range=(0.0, COORDINATE_LIMIT),
           doc="the curve to follow, metres, from its start"),
     Field("from", "points", keyword="source", range=(0.0, COORDINATE_LIMIT),
           doc="the curve the group follows now; default its centreline"),
     Field("keep_speed", "bool", default=True,
           doc="retime so that each walker keeps its speed along its new path"),
     Field("mapping", "choice", default="proportional", choices=MAPPINGS,
           doc="arc length: proportional (ends meet ends) or length (metres kept)"),
     Field("smooth", "number", default=0.0, range=SMOOTH,
           doc="metres of Gaussian smoothing of the drawn curves")),
    "the cage's group walks along a curve, each walker keeping its lateral place",
    prepare=prepare_follow, job=False, summary=_summary))
