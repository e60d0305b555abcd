"""Stitching: join characters whose paths end in one place to characters that start in another.

The edit op ``{"op": "stitch", "from": A, "to": B, "blend": SECONDS}`` finds the
characters whose paths end inside cage ``A`` and those whose paths start inside cage
``B``; this module is the part that needs no cages.  :func:`pair_ends` matches ends to
starts by a minimum-cost assignment, :func:`bridge` fills the gap between two matched
paths with a cubic Hermite curve, so that position and velocity are continuous at both
joins, and :func:`stitch` makes each pair one character: the first path, the bridge,
then the second path shifted in time to begin ``blend`` seconds after the first ends.

Only times move: every point keeps its coordinates, so the interactions of eq. (1) and
(2) are carried over by renumbering their frames.  Spatial ones keep their residuals:
at the two join frames, whose tangents change, ``c`` and ``d`` are rewritten in the new
tangents.  Temporal ones keep their offsets ``g``, so those between a shifted character
and one shifted by a different amount no longer hold as they did; the report counts
them, and the caller decides whether to re-measure or drop them.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from .limits import COORDINATE_LIMIT, TIME_LIMIT, InputError
from .model import Scene, SceneError, SpatialInteractions, TemporalInteractions
from .paths import from_local, local_coordinates, tangents_at

#: Allowed ``blend`` (seconds from the end of one path to the start of the next).
BLEND_RANGE = (0.0, 3600.0)
#: A gap this close to a whole number of frames (in frames) counts as that number, so
#: that rounding in ``t1 - t0`` does not add a frame squeezed against the far end.
_WHOLE_FRAMES = 1e-6


def _points_array(name: str, value: object, rows: int | None = None) -> np.ndarray:
    """``value`` as a finite ``(n, 2)`` float64 array, or SceneError naming ``name``."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or (rows is not None and len(arr) != rows):
        want = f"({rows}, 2)" if rows is not None else "(n, 2)"
        raise SceneError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise SceneError(f"{name}: values must be finite")
    return arr


def _vector(name: str, value: object) -> np.ndarray:
    """``value`` as a finite ``(2,)`` float64 array, or SceneError naming ``name``."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise SceneError(f"{name}: expected 2 finite numbers, got {arr.tolist()!r}")
    return arr


def pair_ends(end_points: np.ndarray, end_dirs: np.ndarray, start_points: np.ndarray,
              start_dirs: np.ndarray, heading_weight: float = 1.0) -> np.ndarray:
    """Match path ends to path starts at least total cost.

    The cost of joining end ``e`` to start ``s`` is the distance from the end point to
    the start point (metres) plus ``heading_weight`` times the angle between the two
    directions (radians, in [0, pi]).  A zero direction (a character standing still)
    has no heading: its angle counts as pi/2, the mean angle to a random heading, so
    such characters are neither preferred nor avoided.

    Parameters
    ----------
    end_points, end_dirs : (a, 2) float64
        Where the paths end and the direction they end in (any length).
    start_points, start_dirs : (b, 2) float64
        Where the paths start and the direction they start in.
    heading_weight : float
        Metres per radian, >= 0; 0 matches by distance alone.

    Returns
    -------
    pairs : (min(a, b), 2) int64
        ``(end row, start row)``, each row of either side at most once, ascending by
        end row; rows index the arrays given, not the scene's characters.
    """
    end_points = _points_array("end_points", end_points)
    end_dirs = _points_array("end_dirs", end_dirs, len(end_points))
    start_points = _points_array("start_points", start_points)
    start_dirs = _points_array("start_dirs", start_dirs, len(start_points))
    if not (math.isfinite(heading_weight) and heading_weight >= 0):
        raise SceneError(f"heading_weight: must be a finite number >= 0, got {heading_weight!r}")
    distance = np.linalg.norm(end_points[:, None, :] - start_points[None, :, :], axis=2)
    dot = end_dirs @ start_dirs.T
    cross = end_dirs[:, :1] * start_dirs[:, 1] - end_dirs[:, 1:] * start_dirs[:, 0]
    # atan2 of |cross| and dot is accurate near 0 and pi, where arccos of a normalised
    # dot product loses half its digits.
    angle = np.arctan2(np.abs(cross), dot)
    still = ~(end_dirs.any(axis=1)[:, None] & start_dirs.any(axis=1)[None, :])
    angle[still] = np.pi / 2
    rows, cols = linear_sum_assignment(distance + heading_weight * angle)
    return np.stack([rows, cols], axis=1).astype(np.int64).reshape(-1, 2)


def bridge_frames(t0: float, t1: float, fps: float) -> int:
    """How many frames :func:`bridge` puts strictly between ``t0`` and ``t1``.

    ``ceil((t1 - t0) fps) - 1``, at least 0: the gap is cut into the fewest equal steps
    no longer than ``1 / fps``.  A gap of at most one frame gets none; a gap of a whole
    number ``n`` of frames gets ``n - 1`` frames exactly ``1 / fps`` apart.
    """
    return max(0, math.ceil((t1 - t0) * fps - _WHOLE_FRAMES) - 1)


def bridge(p0: np.ndarray, v0: np.ndarray, t0: float, p1: np.ndarray, v1: np.ndarray,
           t1: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """The frames strictly between two path ends, on a C1 cubic Hermite curve.

    The curve ``p(t)`` has ``p(t0) = p0``, ``p'(t0) = v0``, ``p(t1) = p1``,
    ``p'(t1) = v1`` (Hermite tangents ``(t1 - t0) v``, so the velocity is continuous
    in time, not only in direction).  The frames at ``t0`` and ``t1`` belong to the two
    paths and are not returned; :func:`bridge_frames` says how many are, evenly spaced
    with steps of at most ``1 / fps``.

    Speed: with ``T = t1 - t0``, ``e = (p1 - p0) / T - (v0 + v1) / 2`` (how far the gap
    is from what the two end velocities would cover on their own) and ``theta`` the
    angle between ``v0`` and ``v1``, the velocity is
    ``(1 - s) v0 + s v1 + 6 s (1 - s) e`` at ``s = (t - t0) / T``, so every speed along
    the curve, and every finite-difference speed between its frames, lies in
    ``[min(|v0|, |v1|) cos(theta / 2) - 1.5 |e|, max(|v0|, |v1|) + 1.5 |e|]``.  For a
    gap the end velocities agree with (``e = 0``, ``theta = 0``) that is exactly
    between the two speeds; a longer or shorter gap speeds up or slows down the middle.

    Parameters
    ----------
    p0, v0 : (2,) float64
        Position (m) and velocity (m/s) at the end of the first path.
    t0 : float
        Time of that end, seconds.
    p1, v1 : (2,) float64
        Position and velocity at the start of the second path.
    t1 : float
        Time of that start, ``>= t0``.
    fps : float
        Frame rate of the bridge, > 0.

    Returns
    -------
    points : (g, 2) float64
    times : (g,) float64
        Strictly increasing, strictly between ``t0`` and ``t1``.
    """
    p0, v0, p1, v1 = (_vector(name, value) for name, value in
                      (("p0", p0), ("v0", v0), ("p1", p1), ("v1", v1)))
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 >= t0):
        raise SceneError(f"bridge: needs finite times with t1 >= t0, got {t0!r} and {t1!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise SceneError(f"bridge: fps must be a finite number > 0, got {fps!r}")
    g = bridge_frames(t0, t1, fps)
    span = t1 - t0
    s = np.arange(1, g + 1, dtype=np.float64) / (g + 1)
    s2, s3 = s * s, s * s * s
    h00, h10 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
    h01, h11 = -2 * s3 + 3 * s2, s3 - s2
    points = (h00[:, None] * p0 + h10[:, None] * (span * v0)
              + h01[:, None] * p1 + h11[:, None] * (span * v1))
    return points, t0 + span * s


def path_ends(scene: Scene, characters: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """First and last points of some characters and the velocities of their end segments.

    These are what :func:`stitch` joins with, so a caller choosing pairs with
    :func:`pair_ends` sees the same velocities (their directions are the headings).

    Parameters
    ----------
    scene : Scene
    characters : (k,) int64

    Returns
    -------
    first_points, first_velocities, last_points, last_velocities : (k, 2) float64
        Velocities in m/s over the first and last segment; zero for a character of
        one frame.
    """
    c = np.asarray(characters, dtype=np.int64)
    start, end = scene.offsets[c], scene.offsets[c + 1] - 1
    # A one-frame character uses its only frame twice: a zero step, so velocity 0.
    second, before_last = np.minimum(start + 1, end), np.maximum(end - 1, start)
    pts, t = scene.points, scene.times
    dt_first = np.where(second > start, t[second] - t[start], 1.0)
    dt_last = np.where(end > before_last, t[end] - t[before_last], 1.0)
    return (pts[start], (pts[second] - pts[start]) / dt_first[:, None],
            pts[end], (pts[end] - pts[before_last]) / dt_last[:, None])


def _checked_pairs(scene: Scene, pairs: np.ndarray, blend: float) -> tuple[np.ndarray, float]:
    """``pairs`` as ``(p, 2)`` int64 and ``blend`` as a float, or a one-line refusal."""
    try:
        if isinstance(blend, bool):
            raise TypeError
        blend = float(blend)
    except (TypeError, ValueError):
        raise InputError(f"stitch: blend must be a number of seconds, got {blend!r}") from None
    lo, hi = BLEND_RANGE
    if not (lo <= blend <= hi):                      # False for NaN too
        raise InputError(f"stitch: blend must be a finite number of seconds in "
                         f"[{lo:g}, {hi:g}], got {blend!r}")
    arr = np.asarray(pairs)
    if arr.size == 0:
        # ``[]`` and ``np.zeros((0, 2))`` are no pairs, whatever dtype numpy gave them.
        arr = np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.dtype.kind not in "iu":
        raise SceneError(f"stitch: pairs must be a (p, 2) array of character indices, got "
                         f"shape {arr.shape} of {arr.dtype}")
    arr = arr.astype(np.int64)
    n = scene.n_characters
    out = np.flatnonzero(((arr < 0) | (arr >= n)).any(axis=1))
    if len(out):
        raise SceneError(f"stitch: pair {int(out[0])} {arr[out[0]].tolist()} names a character "
                         f"outside 0..{n - 1}")
    for k, (a, b) in enumerate(arr.tolist()):
        if a == b:
            raise SceneError(f"stitch: pair {k} joins {scene.describe(a)} to itself")
    flat = arr.ravel()
    order = np.argsort(flat, kind="stable")
    twice = np.flatnonzero(np.diff(flat[order]) == 0)
    if len(twice):
        first, again = order[twice[0]] // 2, order[twice[0] + 1] // 2
        a, b = arr[again].tolist()
        raise SceneError(f"stitch: pair {int(again)} ({scene.describe(a)} to "
                         f"{scene.describe(b)}) uses {scene.describe(int(flat[order[twice[0]]]))}, "
                         f"already in pair {int(first)}")
    return arr, blend


def stitch(scene: Scene, pairs: np.ndarray, blend: float) -> tuple[Scene, dict]:
    """Join each pair ``(a, b)`` into one character: ``a``'s frames, a bridge, ``b``'s frames.

    ``b``'s times are shifted so that its first frame is ``blend`` seconds after ``a``'s
    last; :func:`bridge`, at ``a``'s frame rate, fills the gap with the velocities of
    :func:`path_ends`.  The joined character is ``a``'s row and keeps ``a``'s id, name,
    fps, clip and clip phase; ``b`` is removed and the characters after it move up, and
    the track rows are renumbered in the same relative order.  Interactions of ``b``
    are renumbered onto the joined character (frame ``j`` becomes
    ``len(a) + len(bridge) + j``); those between ``a`` and ``b`` become interactions of
    the joined character with itself, which the data model allows.  Spatial offsets
    ``c``, ``d`` at the join frames are re-expressed so that every residual of eq. (1)
    stays as it was; temporal offsets ``g`` are kept as recorded.  Obstacles, clips
    and metadata are kept; cages are dropped (the caller rebuilds them with
    ``old_to_new``).  The input scene is not changed.

    Parameters
    ----------
    scene : Scene
    pairs : (p, 2) int64
        ``(a, b)`` character indices; no character twice, ``a != b``.
    blend : float
        Seconds from the end of ``a`` to the start of ``b``, in :data:`BLEND_RANGE`;
        0 is refused, as ``b`` would start at the instant ``a`` ends.

    Returns
    -------
    scene : Scene
        A new scene with ``N - p`` characters and ``P + bridge_frames`` points.
    report : dict
        JSON data: ``joined`` (p), ``bridge_frames`` (total), ``old_to_new``
        ((P,) int64, the new row of every old point; not JSON, the one exception),
        ``pairs`` (ids of each joined ``a`` and ``b``), ``shift_s`` (how far each
        ``b`` moved in time), ``internal_interactions`` (spatial and temporal
        interactions that were between ``a`` and ``b``), ``temporal_offsets_changed``
        (temporal interactions whose two sides moved by different shifts, so their
        residual ``t_a - t_b - g`` changed by that difference) and ``spatial_at_joins``
        (spatial interactions at ``a``'s last or ``b``'s first frame, whose ``c`` or
        ``d`` were re-expressed in the new tangent there).

    Raises
    ------
    SceneError
        One line naming the pair's characters: a character twice or joined to itself,
        a blend outside :data:`BLEND_RANGE` (:class:`InputError`), or shifted times
        that would not increase or would leave the time or coordinate range.
    """
    pairs, blend = _checked_pairs(scene, pairs, blend)
    a_of, b_of = pairs[:, 0], pairs[:, 1]
    n, sizes = scene.n_characters, np.diff(scene.offsets)
    _, _, end_pts, end_vel = path_ends(scene, a_of)
    start_pts, start_vel, _, _ = path_ends(scene, b_of)
    t_end = scene.times[scene.offsets[a_of + 1] - 1]
    shift = t_end + blend - scene.times[scene.offsets[b_of]]
    bridges = []
    for k, (a, b) in enumerate(pairs.tolist()):
        t1 = float(t_end[k] + blend)
        pts, t = bridge(end_pts[k], end_vel[k], float(t_end[k]), start_pts[k], start_vel[k],
                        t1, float(scene.fps[a]))
        joined_t = np.concatenate([[t_end[k]], t, scene.track(b) + shift[k]])
        what = None
        if not (np.diff(joined_t) > 0).all():
            what = (f"{scene.describe(b)} shifted by {shift[k]:g} s would not follow "
                    f"{scene.describe(a)}'s last frame at {t_end[k]:g} s with increasing times")
        elif not (np.abs(joined_t) <= TIME_LIMIT).all():
            what = f"the joined times would leave +-{TIME_LIMIT:g} s"
        elif not (np.abs(pts) <= COORDINATE_LIMIT).all():
            what = f"the bridge would leave +-{COORDINATE_LIMIT:g} m"
        if what:
            raise SceneError(f"stitch: pair {k} ({scene.describe(a)} to {scene.describe(b)}, "
                             f"blend {blend:g} s): {what}")
        bridges.append((pts, t))
    gaps = np.array([len(t) for _, t in bridges], dtype=np.int64)

    # Every old character is hosted by a new one: itself, or for a ``b`` its ``a``,
    # where its frames start after ``a``'s frames and the bridge.
    host, lead = np.arange(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    host[b_of], lead[b_of] = a_of, sizes[a_of] + gaps
    time_shift = np.zeros(n)
    time_shift[b_of] = shift
    kept = np.ones(n, dtype=bool)
    kept[b_of] = False
    new_index = np.cumsum(kept) - 1
    new_sizes = sizes.copy()
    new_sizes[a_of] += gaps + sizes[b_of]
    offsets = np.concatenate([[0], np.cumsum(new_sizes[kept])]).astype(np.int64)

    owner = scene.point_character()
    frame = np.arange(scene.n_points, dtype=np.int64) - scene.offsets[owner]
    old_to_new = offsets[new_index[host[owner]]] + lead[owner] + frame
    points = np.empty((int(offsets[-1]), 2))
    times = np.empty(int(offsets[-1]))
    points[old_to_new] = scene.points
    times[old_to_new] = scene.times + time_shift[owner]
    for k, (pts, t) in enumerate(bridges):
        bridge_rows = offsets[new_index[a_of[k]]] + sizes[a_of[k]] + np.arange(len(t))
        points[bridge_rows], times[bridge_rows] = pts, t

    def moved(inter):
        """Character and frame fields of ``inter`` renumbered onto the new scene."""
        return {"a": new_index[host[inter.a]], "i": inter.i + lead[inter.a],
                "b": new_index[host[inter.b]], "j": inter.j + lead[inter.b]}

    temporal = TemporalInteractions(**moved(scene.temporal), g=scene.temporal.g.copy())
    # The kept rows' ranks: 0..N-p-1 in the order the rows were.
    track_rows = np.argsort(np.argsort(scene.track_rows[kept])).astype(np.int64)
    out = Scene(
        names=[name for name, keep in zip(scene.names, kept.tolist()) if keep],
        ids=scene.ids[kept], fps=scene.fps[kept], offsets=offsets, points=points,
        times=times, temporal=temporal,
        obstacles=copy.deepcopy(scene.obstacles), clips=copy.deepcopy(scene.clips),
        clip_index=scene.clip_index[kept], clip_phase=scene.clip_phase[kept], cages=[],
        track_rows=track_rows, metadata=copy.deepcopy(scene.metadata))

    # Join frames, a's last and b's first, are the only frames whose path neighbours
    # changed, so the only ones whose tangent (eq. 1's frame) changed.
    at_join = np.zeros(scene.n_points, dtype=bool)
    at_join[scene.offsets[a_of + 1] - 1] = True
    at_join[scene.offsets[b_of]] = True
    out.spatial = _reexpressed(scene, out, SpatialInteractions(
        **moved(scene.spatial), c=scene.spatial.c.copy(), d=scene.spatial.d.copy()), at_join)

    partner = np.full(n, -1, dtype=np.int64)
    partner[a_of], partner[b_of] = b_of, a_of
    sp, tp = scene.spatial, scene.temporal
    report = {
        "joined": len(pairs),
        "bridge_frames": int(gaps.sum()),
        "old_to_new": old_to_new,
        "pairs": [[int(scene.ids[a]), int(scene.ids[b])] for a, b in pairs.tolist()],
        "shift_s": [float(x) for x in shift],
        "internal_interactions": int((partner[sp.a] == sp.b).sum()
                                     + (partner[tp.a] == tp.b).sum()),
        "temporal_offsets_changed": int((time_shift[tp.a] != time_shift[tp.b]).sum()),
        "spatial_at_joins": int((at_join[scene.offsets[sp.a] + sp.i]
                                 | at_join[scene.offsets[sp.b] + sp.j]).sum()),
    }
    return out, report


def _reexpressed(before: Scene, after: Scene, inter: SpatialInteractions,
                 at_join: np.ndarray) -> SpatialInteractions:
    """``inter`` (renumbered onto ``after``) with ``c`` and ``d`` re-expressed at join frames.

    Eq. (1) measures offsets in units of the unnormalised tangent.  At a join frame the
    tangent was extrapolated from the path's own end and now reaches into the bridge
    (or the other path), so the same ``(cx, cy)`` would stand for another offset: on
    zara01 up to metres.  Rewriting them in the new tangent keeps the offset they stand
    for, and so every residual of eq. (1), as it was.  Where the new tangent is zero
    (the neighbours on both sides coincide) no coordinates can say that; those are kept.

    Parameters
    ----------
    before, after : Scene
        The scene before the stitch and the stitched one (``after.spatial`` unused).
    inter : SpatialInteractions
        ``before.spatial`` renumbered onto ``after``, row for row; changed in place.
    at_join : (P,) bool
        Which of ``before``'s points are join frames.
    """
    old = before.spatial
    # c is measured in b's frame, d in a's.
    for coords, who, frame in ((inter.c, "b", "j"), (inter.d, "a", "i")):
        char, index = getattr(old, who), getattr(old, frame)
        rows = np.flatnonzero(at_join[before.offsets[char] + index])
        t_old = tangents_at(before.points, before.offsets, char[rows], index[rows])
        t_new = tangents_at(after.points, after.offsets, getattr(inter, who)[rows],
                            getattr(inter, frame)[rows])
        ok = t_new.any(axis=1)
        rows, t_old, t_new = rows[ok], t_old[ok], t_new[ok]
        coords[rows] = local_coordinates(from_local(coords[rows], t_old), t_new)
    return inter
