"""Scenes made from parts of scenes: cut out, remove, append and place characters.

These are the model operations behind copying, pasting, deleting and duplicating
characters.  Each is a pure function: it returns a new scene whose arrays are all its
own (but for cages, values never changed once built, which it may share) and leaves its
inputs untouched.  None of them builds a cage (that is the geometry
layer's job); :func:`remap_cage` keeps a cage through a removal and says whether the
kept part is still exactly what the cage was, so the caller knows when to rebuild it.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from collections.abc import Collection
from typing import Any

import numpy as np

from ..geometry.padding import run_padding
from ..geometry.placement import similarity
from .limits import TIME_LIMIT, check_coordinates
from .model import Cage, Clip, Obstacles, Scene, SceneError, copy_record, records_equal

#: The two ends of an interaction: character field and frame field.
_ENDS = (("a", "i"), ("b", "j"))
#: Cage arrays with one row per enclosed point besides ``point_indices`` (``rest`` is
#: empty in cages of format-1 files).
_PER_POINT = ("mvc", "padding", "rest")
#: A name that already ends in " copy" or " copy N" (group 1 is the name before it).
_COPY_SUFFIX = re.compile(r"^(.*) copy(?: \d+)?$", re.DOTALL)


# -- cutting characters out --------------------------------------------------------------
def extract(scene: Scene, point_indices: np.ndarray,
            clip_speeds: np.ndarray | None = None) -> tuple[Scene, np.ndarray]:
    """The enclosed parts of the paths as a scene of their own.

    Every run of consecutive enclosed frames of one character becomes one character
    (a path that enters the selection twice gives two).  A run of one frame is kept:
    the model allows single-frame characters (``validate`` asks for one point), as the
    importers do.

    Parameters
    ----------
    scene : Scene
    point_indices : (k,) int64
        Ascending rows of ``scene.points``.
    clip_speeds : (C,) float64, optional
        Travel speed in m/s of each clip's loop, ``LoopedClip.build(clip).speed`` of
        :mod:`crowdcage_app.motion.gait`.  It is not stored in the clip and this layer
        may not import ``motion``, so the caller supplies it.  Needed only when a run of
        a character with a clip starts after that character's first frame.

    Returns
    -------
    part : Scene
        Per run: the character's name (the caller renames), its id for its first run
        and fresh ids above every id of ``scene`` for later ones (so that ``part`` is
        valid; the caller assigns its own), fps, points, times, and its clip, with
        ``clip_phase`` shifted so that the clip time at the run's first frame is what
        it was there.  Only the clips used, ``clip_index`` renumbered (-1 stays -1).
        Interactions whose two ends both lie in runs, at their new characters and
        frames; ``c``, ``d`` and ``g`` as recorded (at a run's first and last frame the
        tangent is now one-sided, so ``c`` and ``d`` there refer to a slightly
        different frame than before).  No obstacles, no cages, ``track_rows`` in run
        order, empty ``metadata``.
    source : (k,) int64
        For each point of ``part``, its row in ``scene`` (``point_indices``, as every
        run is kept).

    Raises
    ------
    SceneError
        ``point_indices`` are not ascending rows, or ``clip_speeds`` is needed and
        missing or not one speed > 0 per clip.
    """
    rows = _indices(point_indices, scene.n_points, "point_indices", "points", ascending=True)
    owner, start = _runs(scene.offsets, rows)
    characters, firsts = owner[start], rows[start]
    offsets = np.append(np.flatnonzero(start), len(rows)).astype(np.int64)
    old_to_new = np.full(scene.n_points, -1, dtype=np.int64)
    old_to_new[rows] = np.arange(len(rows))
    clip = scene.clip_index[characters]
    used = np.unique(clip[clip >= 0])
    part = Scene(
        names=[scene.names[c] for c in characters.tolist()],
        ids=_run_ids(scene.ids, characters), fps=scene.fps[characters], offsets=offsets,
        points=scene.points[rows], times=scene.times[rows],
        spatial=_renumbered(scene.spatial, scene.offsets, old_to_new, offsets),
        temporal=_renumbered(scene.temporal, scene.offsets, old_to_new, offsets),
        clips=[copy_record(scene.clips[k]) for k in used.tolist()],
        clip_index=np.where(clip >= 0, np.searchsorted(used, clip), -1).astype(np.int64),
        clip_phase=_phase_at(scene, characters, firsts, clip_speeds),
        track_rows=np.arange(len(characters), dtype=np.int64))
    return part, rows


def _runs(offsets: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Character ``(k,)`` of each of the ascending ``rows (k,)``, and whether the row
    starts a run ``(k,)`` bool (a run: consecutive frames of one character)."""
    owner = np.searchsorted(offsets, rows, side="right") - 1
    start = np.ones(len(rows), dtype=bool)
    start[1:] = (np.diff(rows) != 1) | (np.diff(owner) != 0)
    return owner, start


def _run_ids(ids: np.ndarray, characters: np.ndarray) -> np.ndarray:
    """Ids ``(r,)`` of runs of ``characters (r,)`` (non-decreasing): a character's first
    run keeps its id, later runs get fresh ones after every id in ``ids``."""
    later = np.zeros(len(characters), dtype=bool)
    later[1:] = characters[1:] == characters[:-1]
    out = ids[characters]
    if later.any():
        out[later] = _fresh_ids(ids, int(later.sum()))
    return out


def _fresh_ids(ids: np.ndarray, count: int) -> np.ndarray:
    """``count`` ids ``(count,)`` after the largest of ``ids`` (from 0 if there is none)."""
    first = int(ids.max()) + 1 if len(ids) else 0
    if first + count - 1 > np.iinfo(np.int64).max:
        raise SceneError(f"ids: no {count} fresh ids left after {first - 1}")
    return np.arange(first, first + count, dtype=np.int64)


def _phase_at(scene: Scene, characters: np.ndarray, rows: np.ndarray,
              clip_speeds: np.ndarray | None) -> np.ndarray:
    """Clip phases ``(r,)`` of new characters that begin at ``rows (r,)`` of
    ``characters (r,)``, so that they play there the clip time those play there now.

    Clip time is ``clip_phase + s / v`` with ``s`` the arc length from the first frame
    (:mod:`crowdcage_app.motion.follow`), so the new phase adds the arc length walked
    up to the run.  Characters without a clip keep their phase.
    """
    phase = scene.clip_phase[characters]
    clip = scene.clip_index[characters]
    moves = (clip >= 0) & (rows > scene.offsets[characters])
    if not moves.any():
        return phase
    speeds = _speeds(clip_speeds, len(scene.clips), scene.describe(int(characters[moves][0])))
    walked = _arc_length(scene.points, scene.offsets)
    start = scene.offsets[characters[moves]]
    phase[moves] += (walked[rows[moves]] - walked[start]) / speeds[clip[moves]]
    return phase


def _speeds(clip_speeds: np.ndarray | None, n_clips: int, who: str) -> np.ndarray:
    if clip_speeds is None:
        raise SceneError(f"clip_speeds: needed to shift the clip phase of {who}, whose "
                         f"part starts after its first frame")
    speeds = np.asarray(clip_speeds, dtype=np.float64)
    if speeds.shape != (n_clips,) or not (np.isfinite(speeds) & (speeds > 0)).all():
        raise SceneError(f"clip_speeds: expected one finite loop speed > 0 per clip "
                         f"({n_clips}), got {speeds.tolist()!r}")
    return speeds


def _arc_length(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Running sum ``(P,)`` of the step lengths, with no step into a character's first
    point: a frame's arc length is its value minus its character's first frame's (the
    sums :mod:`crowdcage_app.motion.follow` makes, so the phases agree with it)."""
    step = np.zeros(len(points))
    step[1:] = np.linalg.norm(np.diff(points, axis=0), axis=1)
    step[offsets[:-1]] = 0.0
    return np.cumsum(step)


def _renumbered(inter: Any, offsets: np.ndarray, old_to_new: np.ndarray,
                new_offsets: np.ndarray) -> Any:
    """Interactions ``inter`` whose two ends both survive, at their new characters and
    frames; every other field (``c``, ``d``, ``g``) as it was.

    Parameters
    ----------
    inter : SpatialInteractions or TemporalInteractions
    offsets : (N + 1,) int64
        CSR offsets of the scene ``inter`` refers to.
    old_to_new : (P,) int64
        New row of every point, -1 for removed ones.
    new_offsets : (N' + 1,) int64
        CSR offsets of the new scene.
    """
    new = {who: old_to_new[offsets[getattr(inter, who)] + getattr(inter, frame)]
           for who, frame in _ENDS}
    keep = (new["a"] >= 0) & (new["b"] >= 0)
    fields = {name: getattr(inter, name)[keep] for name in type(inter).ARRAYS}
    for who, frame in _ENDS:
        rows = new[who][keep]
        owner = np.searchsorted(new_offsets, rows, side="right") - 1
        fields[who], fields[frame] = owner, rows - new_offsets[owner]
    return type(inter)(**fields)


# -- removing characters -----------------------------------------------------------------
def without_characters(scene: Scene, characters: np.ndarray) -> tuple[Scene, np.ndarray]:
    """The scene without some characters and every interaction that touches them.

    Parameters
    ----------
    scene : Scene
    characters : (r,) int64
        Character indices to remove, in any order (repeats allowed).

    Returns
    -------
    rest : Scene
        The other characters in their order, interactions renumbered, ``track_rows``
        in the same relative order renumbered ``0..N'-1``, every clip (``clip_index``
        unchanged), the obstacles, and the cages that keep points
        (:func:`remap_cage`; whole characters go, so each kept cage is exact).
    old_to_new : (P,) int64
        New row of every point of ``scene``, -1 for removed ones.

    Raises
    ------
    SceneError
        ``characters`` are not character indices of ``scene``.
    """
    gone = _indices(characters, scene.n_characters, "characters", "characters")
    keep = np.ones(scene.n_characters, dtype=bool)
    keep[gone] = False
    kept_points = np.repeat(keep, np.diff(scene.offsets))
    old_to_new = np.where(kept_points, np.cumsum(kept_points) - 1, -1).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(np.diff(scene.offsets)[keep])]).astype(np.int64)
    cages = (remap_cage(cage, old_to_new, scene.offsets)[0] for cage in scene.cages)
    rest = Scene(
        names=[name for name, k in zip(scene.names, keep.tolist()) if k],
        ids=scene.ids[keep], fps=scene.fps[keep], offsets=offsets,
        points=scene.points[kept_points], times=scene.times[kept_points],
        spatial=_renumbered(scene.spatial, scene.offsets, old_to_new, offsets),
        temporal=_renumbered(scene.temporal, scene.offsets, old_to_new, offsets),
        obstacles=copy_record(scene.obstacles), clips=[copy_record(c) for c in scene.clips],
        clip_index=scene.clip_index[keep], clip_phase=scene.clip_phase[keep],
        cages=[cage for cage in cages if cage is not None],
        # Ranks of the kept rows: the same top-to-bottom order, without gaps.
        track_rows=np.argsort(np.argsort(scene.track_rows[keep])).astype(np.int64),
        metadata=copy.deepcopy(scene.metadata))
    return rest, old_to_new


def remap_cage(cage: Cage, old_to_new: np.ndarray, offsets: np.ndarray
               ) -> tuple[Cage | None, bool]:
    """A cage after points of its scene were removed and the rest renumbered in order.

    Parameters
    ----------
    cage : Cage
    old_to_new : (P,) int64
        New row of every point of the old scene, -1 for removed ones; the kept points
        are numbered ``0, 1, 2, ...`` in their old order (a removal).
    offsets : (N + 1,) int64
        CSR offsets of the old scene: the cage's runs and characters are read from
        them, and a character is gone when none of its points is kept.

    Returns
    -------
    cage : Cage or None
        None when none of the cage's points is kept.  Otherwise a new cage (no array
        shared with ``cage``): ``point_indices`` renumbered, the rows of the kept
        points of ``mvc``, ``padding`` and ``rest``, for a temporal cage the ``rows``
        of the characters still there, every other field as it was.  When exact and
        the cage has rest locations and run depths, ``padding`` is derived from them
        again as a file load would (equal to the kept rows up to rounding).
    exact : bool
        True (also with None) when every character the cage touches keeps all its
        points or none: each run of the cage is then kept whole or dropped, still
        starts and ends where its path does, so the kept points deform exactly as
        before (same mesh, coordinates and padding; the boundary is not tightened) and
        ``padding_depths`` holds the kept runs' depths.  False when a touched character
        lost only some points: the padding of its runs is stale and
        ``padding_depths`` is empty; rebuild the cage around its kept points.

    Raises
    ------
    SceneError
        ``old_to_new`` does not number the kept points in order from 0.
    """
    old_to_new = np.asarray(old_to_new, dtype=np.int64)
    if old_to_new.shape != (int(offsets[-1]),):
        raise SceneError(f"old_to_new: expected one row per point ({int(offsets[-1])}), "
                         f"got shape {old_to_new.shape}")
    kept_points = old_to_new >= 0
    if not np.array_equal(old_to_new[kept_points], np.arange(int(kept_points.sum()))):
        raise SceneError("old_to_new: must number the kept points 0, 1, 2, ... in their order")
    new_rows = old_to_new[cage.point_indices]
    kept = new_rows >= 0
    if not kept.any():
        return None, True
    kept_count = np.add.reduceat(kept_points.astype(np.int64), offsets[:-1])
    whole = (kept_count == 0) | (kept_count == np.diff(offsets))
    owner, start = _runs(offsets, cage.point_indices)
    exact = bool(whole[owner].all())
    fields = {"point_indices": new_rows[kept]}
    for name in _PER_POINT:
        value = getattr(cage, name)
        fields[name] = value[kept] if len(value) else value.copy()
    if cage.space == "temporal":
        fields["rows"] = cage.rows[kept_count > 0]
    if len(cage.padding_depths):
        fields["padding_depths"] = (cage.padding_depths[kept[start]] if exact
                                    else np.zeros(0, dtype=np.float64))
    if exact and len(cage.padding_depths) and len(cage.rest):
        # The weights a file load derives from the rest locations and run depths: the
        # same up to rounding (run arc lengths are prefix sums over the enclosed points,
        # which the dropped runs no longer add to), and a saved cage comes back equal.
        new_offsets = np.concatenate([[0], np.cumsum(kept_count[kept_count > 0])])
        fields["padding"] = run_padding(fields["rest"], new_offsets, fields["point_indices"],
                                        fields["padding_depths"])
    others = {name: getattr(cage, name).copy() for name in Cage.ARRAYS if name not in fields}
    return dataclasses.replace(cage, params=copy.deepcopy(cage.params), **fields, **others), exact


# -- appending a scene -------------------------------------------------------------------
def append_scene(scene: Scene, other: Scene) -> tuple[Scene, slice]:
    """``scene`` with ``other``'s characters after its own.

    Parameters
    ----------
    scene, other : Scene

    Returns
    -------
    joined : Scene
        ``other``'s characters with fresh ids (after ``scene``'s largest) and names
        made unique (:func:`unique_name`), its clips after ``scene``'s (those equal
        to one of ``scene``'s given that one), its interactions at its new character indices, its
        obstacles after ``scene``'s, its ``track_rows`` below ``scene``'s.  ``scene``'s
        cages are kept: their points keep their rows, as ``other``'s come after them
        (a temporal cage's ``rows`` gains the new characters' track rows, as the model
        asks for one per character).  ``other``'s cages are dropped, ``scene``'s
        metadata is kept.
    points : slice
        The rows of ``joined.points`` that ``other``'s characters occupy.
    """
    n, p = scene.n_characters, scene.n_points
    taken = set(scene.names)
    names = []
    for name in other.names:
        names.append(unique_name(name, taken))
        taken.add(names[-1])
    rows = n + other.track_rows
    clips, clip_at = _clips_joined(scene.clips, other.clips)
    joined = Scene(
        names=list(scene.names) + names,
        ids=np.concatenate([scene.ids, _fresh_ids(scene.ids, other.n_characters)]),
        fps=np.concatenate([scene.fps, other.fps]),
        offsets=np.concatenate([scene.offsets, p + other.offsets[1:]]),
        points=np.concatenate([scene.points, other.points]),
        times=np.concatenate([scene.times, other.times]),
        spatial=_joined(scene.spatial, other.spatial, n),
        temporal=_joined(scene.temporal, other.temporal, n),
        obstacles=Obstacles(
            points=np.concatenate([scene.obstacles.points, other.obstacles.points]),
            offsets=np.concatenate([scene.obstacles.offsets, len(scene.obstacles.points)
                                    + other.obstacles.offsets[1:]])),
        clips=clips,
        # -1 (no clip) picks the -1 appended.
        clip_index=np.concatenate([scene.clip_index, np.append(clip_at, -1)[other.clip_index]]),
        clip_phase=np.concatenate([scene.clip_phase, other.clip_phase]),
        cages=[_with_rows(cage, rows) for cage in scene.cages],
        track_rows=np.concatenate([scene.track_rows, rows]),
        metadata=copy.deepcopy(scene.metadata))
    return joined, slice(p, p + other.n_points)


def unique_name(name: str, taken: Collection[str]) -> str:
    """``name``, or when it is taken ``"<name> copy"``, ``"<name> copy 2"``, ...: the
    first that is not.

    A name that already ends in ``" copy"`` or ``" copy N"`` counts from its base, so a
    copy of ``"x copy"`` is ``"x copy 2"``, not ``"x copy copy"``.
    """
    if name not in taken:
        return name
    match = _COPY_SUFFIX.match(name)
    base = match.group(1) if match else name
    candidate, k = f"{base} copy", 1
    while candidate in taken:
        k += 1
        candidate = f"{base} copy {k}"
    return candidate


def _joined(first: Any, second: Any, shift: int) -> Any:
    """Interactions ``first`` then ``second`` with ``second``'s characters shifted."""
    moved = {"a": second.a + shift, "b": second.b + shift}
    return type(first)(**{name: np.concatenate([getattr(first, name),
                                                moved.get(name, getattr(second, name))])
                          for name in type(first).ARRAYS})


def _with_rows(cage: Cage, rows: np.ndarray) -> Cage:
    """``cage`` itself (cages are values, never changed once built, so the new scene
    may share it); a temporal one gets the track ``rows (n,)`` of the appended
    characters, as it needs one row per character.  It holds none of their points, so
    any rows would do; theirs keep ``Cage.rows`` what it records, the rows the
    characters are at."""
    if cage.space != "temporal":
        return cage
    return dataclasses.replace(cage, rows=np.concatenate([cage.rows, rows.astype(np.float64)]))


def _clips_joined(first: list[Clip], second: list[Clip]) -> tuple[list[Clip], np.ndarray]:
    """``first``'s clips then those of ``second`` that are not equal to one of them, and
    where each of ``second``'s went ``(len(second),)``: pasting a copy within a scene
    keeps one clip, not one more per paste."""
    clips = [copy_record(c) for c in first]
    where = np.empty(len(second), dtype=np.int64)
    for k, clip in enumerate(second):
        same = next((i for i, c in enumerate(clips) if records_equal(c, clip)), None)
        if same is None:
            clips.append(copy_record(clip))
            same = len(clips) - 1
        where[k] = same
    return clips, where


# -- placing a scene ---------------------------------------------------------------------
def placed(scene: Scene, translate: tuple[float, float] = (0.0, 0.0), rotate: float = 0.0,
           about: tuple[float, float] = (0.0, 0.0), time_offset: float = 0.0) -> Scene:
    """A copy of ``scene`` moved rigidly in space and shifted in time.

    Parameters
    ----------
    scene : Scene
    translate : (2,) float64
        Metres, applied after the rotation.
    rotate : float
        Degrees, counter-clockwise, about ``about``.
    about : (2,) float64
        The fixed point of the rotation, metres.
    time_offset : float
        Seconds added to every time.

    Returns
    -------
    Scene
        Points and obstacles moved by ``p' = about + R (p - about) + translate``,
        times shifted; interactions, clips and track rows as they were.  The cages are
        dropped (this places pasted characters, which come without cages).

    Raises
    ------
    SceneError
        An argument is not finite, or a moved point or time falls outside the model's
        limits (:mod:`.limits`).
    """
    translate = _vector(translate, "translate")
    about = _vector(about, "about")
    rotate = _number(rotate, "rotate")
    shift = _number(time_offset, "time_offset")

    def move(points: np.ndarray) -> np.ndarray:
        return similarity(points, translate, rotate, 1.0, about)

    moved = copy_record(dataclasses.replace(scene, cages=[]))
    # The interactions need nothing: c and d are measured in the tangent/normal frames
    # of the paths (eq. 1), which turn with the points, and g is a difference of times,
    # which a common shift keeps.  Clip phases follow arc lengths, which do not change.
    moved.points = move(scene.points)
    moved.obstacles.points = move(scene.obstacles.points)
    moved.times = scene.times + shift
    check_coordinates("placed points", moved.points)
    check_coordinates("placed obstacles", moved.obstacles.points)
    check_coordinates("placed times", moved.times, TIME_LIMIT, "s")
    return moved


# -- argument checks ---------------------------------------------------------------------
def _indices(values: Any, n: int, what: str, of: str, ascending: bool = False) -> np.ndarray:
    """``values`` as a new ``(k,)`` int64 array of indices into ``n`` ``of``, or
    SceneError naming ``what``."""
    index = np.asarray(values)
    if index.ndim != 1 or (index.size and index.dtype.kind not in "iu"):
        raise SceneError(f"{what}: expected a (k,) array of integers, got shape "
                         f"{index.shape} of {index.dtype}")
    index = index.astype(np.int64)
    if len(index) and (index.min() < 0 or index.max() >= n
                       or (ascending and (np.diff(index) <= 0).any())):
        order = "ascending " if ascending else ""
        raise SceneError(f"{what}: must be {order}indices of the {n} {of}")
    return index


def _vector(value: Any, what: str) -> np.ndarray:
    try:
        vector = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        vector = np.zeros(0)
    if vector.shape != (2,) or not np.isfinite(vector).all():
        raise SceneError(f"{what}: expected two finite numbers (x, y), got {value!r}")
    return vector


def _number(value: Any, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not np.isfinite(number):
        raise SceneError(f"{what}: must be a finite number, got {value!r}")
    return number
