"""Checks that a :class:`~crowdcage_app.scene.model.Scene` obeys the data model.

Every failure raises :class:`SceneError` with a message that names the field and, where
one is to blame, the character, so a broken file or importer says what is wrong.
"""

from __future__ import annotations

import weakref

from collections.abc import Collection
from typing import Any

import numpy as np

from .limits import COORDINATE_LIMIT, TIME_LIMIT, check_coordinates
from .model import Cage, Scene, SceneError


def check_array(owner: str, name: str, value: Any, dtype: str, trailing: tuple[int, ...],
                length: int | None = None, finite: bool = True) -> None:
    """Raise unless ``value`` is an ndarray of ``dtype`` with the given trailing shape.

    ``-1`` in ``trailing`` accepts any size; ``length`` fixes the first dimension.
    Float arrays must be finite unless ``finite`` is False (the caller checks, to
    name the character).
    """
    where = f"{owner}.{name}"
    if not isinstance(value, np.ndarray):
        raise SceneError(f"{where}: expected an array, got {type(value).__name__}")
    if value.dtype != np.dtype(dtype):
        raise SceneError(f"{where}: expected dtype {dtype}, got {value.dtype}")
    if value.ndim != 1 + len(trailing) or any(
            t != -1 and s != t for s, t in zip(value.shape[1:], trailing)):
        want = ", ".join(["n"] + ["*" if t == -1 else str(t) for t in trailing])
        raise SceneError(f"{where}: expected shape ({want}), got {value.shape}")
    if length is not None and len(value) != length:
        raise SceneError(f"{where}: expected {length} rows, got {len(value)}")
    if finite and value.dtype.kind == "f" and not np.isfinite(value).all():
        bad = np.argwhere(~np.isfinite(value))[0]
        raise SceneError(f"{where}: non-finite value at index {tuple(int(b) for b in bad)}")


def check_record_arrays(owner: str, record: Any, lengths: dict[str, int] | None = None,
                        skip_finite: tuple[str, ...] = ()) -> None:
    """Check every array field a record class lists in ``ARRAYS``."""
    for name, (dtype, trailing) in type(record).ARRAYS.items():
        check_array(owner, name, getattr(record, name), dtype, trailing,
                    (lengths or {}).get(name), finite=name not in skip_finite)


def check_offsets(owner: str, offsets: np.ndarray, total: int, min_size: int) -> None:
    """CSR offsets start at 0, end at ``total`` and give every part ``min_size`` rows."""
    if len(offsets) == 0 or offsets[0] != 0:
        raise SceneError(f"{owner}.offsets: must start at 0")
    if offsets[-1] != total:
        raise SceneError(f"{owner}.offsets: ends at {int(offsets[-1])} but there are {total} points")
    small = np.flatnonzero(np.diff(offsets) < min_size)
    if len(small):
        raise SceneError(f"{owner}.offsets: part {int(small[0])} has fewer than {min_size} points")


def first_time_reversal(times: np.ndarray, offsets: np.ndarray) -> int | None:
    """First point ``k`` whose next frame (same character) is not later, or None.

    Parameters
    ----------
    times : (P,) float64
    offsets : (N + 1,) int64
    """
    if len(times) < 2:
        return None
    step_ok = times[1:] > times[:-1]
    step_ok[offsets[1:-1] - 1] = True  # the step from one character to the next
    bad = np.flatnonzero(~step_ok)
    return int(bad[0]) if len(bad) else None


def _character_of(scene: Scene, point: int) -> int:
    return int(np.searchsorted(scene.offsets, point, side="right") - 1)


def validate(scene: Scene, derived: Collection[str] = ()) -> Scene:
    """Raise :class:`SceneError` unless ``scene`` is consistent; return it otherwise.

    Parameters
    ----------
    scene : Scene
    derived : collection of str
        Ids of cages whose mean value coordinates are about to be left out of a file
        (a load computes them from the rest locations): their shape is checked, their
        values are not.
    """
    n = len(scene.names)
    if not all(isinstance(s, str) for s in scene.names):
        raise SceneError("names: every character name must be a string")
    p = len(scene.points) if isinstance(scene.points, np.ndarray) and scene.points.ndim else 0
    check_record_arrays("scene", scene, {
        "ids": n, "fps": n, "offsets": n + 1, "clip_index": n, "clip_phase": n, "times": p,
        "track_rows": n},
        skip_finite=("points", "times"))
    check_offsets("scene", scene.offsets, p, 1)
    if len(np.unique(scene.ids)) != n:
        dup = scene.ids[np.flatnonzero(np.diff(np.sort(scene.ids)) == 0)[0]]
        raise SceneError(f"ids: character id {int(dup)} is used more than once")
    if not np.array_equal(np.sort(scene.track_rows), np.arange(n)):
        raise SceneError("track_rows: must give every character its own row 0..N-1")
    if n and (scene.fps <= 0).any():
        c = int(np.flatnonzero(scene.fps <= 0)[0])
        raise SceneError(f"fps: {scene.describe(c)} has frame rate {scene.fps[c]}, must be > 0")
    for name, values, limit, unit in (("points", scene.points, COORDINATE_LIMIT, "m"),
                                      ("times", scene.times, TIME_LIMIT, "s")):
        fine = np.abs(values) <= limit              # False for NaN too
        bad = np.flatnonzero(~(fine.all(axis=1) if fine.ndim > 1 else fine))
        if len(bad):
            c = _character_of(scene, int(bad[0]))
            raise SceneError(f"{name}: {scene.describe(c)} has a value outside +-{limit:g} "
                             f"{unit} (or not finite) at frame "
                             f"{int(bad[0] - scene.offsets[c])}: {values[bad[0]].tolist()}")
    k = first_time_reversal(scene.times, scene.offsets)
    if k is not None:
        c = _character_of(scene, k)
        frame = k + 1 - int(scene.offsets[c])
        raise SceneError(f"times: {scene.describe(c)} does not increase at frame {frame} "
                         f"({float(scene.times[k]):g} s then {float(scene.times[k + 1]):g} s)")
    _check_interactions("spatial", scene.spatial, scene)
    _check_interactions("temporal", scene.temporal, scene)
    check_record_arrays("obstacles", scene.obstacles)
    check_coordinates("obstacles.points", scene.obstacles.points)
    check_offsets("obstacles", scene.obstacles.offsets, len(scene.obstacles.points), 3)
    if len(scene.clip_index) and (
            (scene.clip_index < -1) | (scene.clip_index >= len(scene.clips))).any():
        c = int(np.flatnonzero((scene.clip_index < -1) | (scene.clip_index >= len(scene.clips)))[0])
        raise SceneError(f"clip_index: {scene.describe(c)} refers to clip "
                         f"{int(scene.clip_index[c])} but the scene has {len(scene.clips)}")
    for k, clip in enumerate(scene.clips):
        for key, arr in clip.arrays.items():
            check_array(f"clips[{k}].arrays", key, arr, str(arr.dtype), (-1,) * (arr.ndim - 1))
    seen: set[str] = set()
    for cage in scene.cages:
        if cage.id in seen:
            raise SceneError(f"cages: id {cage.id!r} is used more than once")
        seen.add(cage.id)
        values_of_mvc = cage.id not in derived
        # A cage is a value, never changed once built: checked once for a scene of its
        # size (an autosave of a big crowd checks its cage every minute otherwise).
        if _checked_cages.get(cage) not in ((p, n, values_of_mvc), (p, n, True)):
            check_cage(cage, p, n, values_of_mvc=values_of_mvc)
            _checked_cages[cage] = (p, n, values_of_mvc)
    return scene


#: The cages :func:`check_cage` passed, with the scene sizes and the mvc check they passed.
_checked_cages: "weakref.WeakKeyDictionary[Cage, tuple[int, int, bool]]" = weakref.WeakKeyDictionary()


def _check_interactions(kind: str, inter: Any, scene: Scene) -> None:
    owner = f"{kind}_interactions"
    k = len(inter.a)
    check_record_arrays(owner, inter, {name: k for name in type(inter).ARRAYS})
    n = scene.n_characters
    sizes = np.diff(scene.offsets)
    for who, frame in (("a", "i"), ("b", "j")):
        chars, frames = getattr(inter, who), getattr(inter, frame)
        out = (chars < 0) | (chars >= n)
        if out.any():
            r = int(np.flatnonzero(out)[0])
            raise SceneError(f"{owner}.{who}: interaction {r} names character {int(chars[r])}, "
                             f"the scene has {n}")
        out = (frames < 0) | (frames >= sizes[chars])
        if out.any():
            r = int(np.flatnonzero(out)[0])
            raise SceneError(f"{owner}.{frame}: interaction {r} names frame {int(frames[r])} of "
                             f"{scene.describe(int(chars[r]))}, which has {int(sizes[chars[r]])}")


def check_cage(cage: Cage, n_points: int, n_characters: int, values_of_mvc: bool = True) -> None:
    """Raise unless the cage's arrays agree with each other and with the scene's size.

    ``values_of_mvc=False`` skips the finiteness of the coordinates (the largest
    array of a scene), for a save that leaves them out of the file.
    """
    owner = f"cage {cage.id!r}"
    if cage.space not in Cage.SPACES:
        raise SceneError(f"{owner}.space: {cage.space!r} is not one of {Cage.SPACES}")
    k = len(cage.point_indices)
    check_record_arrays(owner, cage, {"mvc": k, "padding": k},
                        skip_finite=() if values_of_mvc else ("mvc",))
    m = len(cage.boundary)
    if m < 3:
        raise SceneError(f"{owner}.boundary: a cage needs at least 3 vertices, got {m}")
    if cage.mvc.shape[1] != m:
        raise SceneError(f"{owner}.mvc: has {cage.mvc.shape[1]} columns for {m} boundary vertices")
    if len(cage.vertices) < m or not np.array_equal(cage.vertices[:m], cage.boundary):
        raise SceneError(f"{owner}.vertices: must start with the {m} boundary vertices")
    if len(cage.triangles) and (cage.triangles.min() < 0 or cage.triangles.max() >= len(cage.vertices)):
        raise SceneError(f"{owner}.triangles: index out of range of {len(cage.vertices)} vertices")
    if k and (cage.point_indices.min() < 0 or cage.point_indices.max() >= n_points
              or (np.diff(cage.point_indices) <= 0).any()):
        raise SceneError(f"{owner}.point_indices: must be ascending rows of the {n_points} points")
    if ((cage.padding < 0) | (cage.padding > 1)).any():
        raise SceneError(f"{owner}.padding: weights must lie in [0, 1]")
    mode = cage.boundary_interactions
    if cage.space == "spatial" and mode not in Cage.BOUNDARY_INTERACTIONS:
        raise SceneError(f"{owner}.params.boundary_interactions: {mode!r} is not one of "
                         f"{', '.join(Cage.BOUNDARY_INTERACTIONS)}")
    if len(cage.rest) not in (0, k):
        raise SceneError(f"{owner}.rest: has {len(cage.rest)} rows for {k} enclosed points")
    if len(cage.deformed) not in (0, len(cage.vertices)):
        raise SceneError(f"{owner}.deformed: has {len(cage.deformed)} rows for "
                         f"{len(cage.vertices)} mesh vertices")
    if cage.space == "spatial" and len(cage.rows):
        raise SceneError(f"{owner}.rows: a spatial cage has no track rows, got {len(cage.rows)}")
    if cage.space == "temporal" and len(cage.rows) != n_characters:
        raise SceneError(f"{owner}.rows: a temporal cage needs one row per character "
                         f"({n_characters}), got {len(cage.rows)}")
