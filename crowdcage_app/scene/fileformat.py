"""``.crowd`` scene files: a zip of ``manifest.json`` and one ``.npy`` per array.

The manifest holds the format name and version, the JSON-able fields, and for each
array field a ``{"$array": "arrays/<path>.npy"}`` reference.  Model dataclasses are
written as ``{"$record": "<ClassName>", "fields": {...}}``, so fields added to the model
are saved without touching this module, and fields missing from older files take
their defaults.  Arrays are stored uncompressed (``ZIP_STORED``): a 230,600-point scene
is about 6 MB and loads as fast as the disk reads it.

Saving is atomic: the zip is written to a temporary file in the target's folder,
flushed and fsynced, then renamed over the target, so a crash, a full disk or an
exception mid-save leaves the previous file as it was and no temporary file behind.
Arrays larger than :data:`WRITEBACK_BYTES` are written in pieces, the kernel asked to
start writing each to the disk at once, so that the disk works while the next piece
is checksummed and copied (row e: 13 ms off a 160 ms save, 17 ms off one of 240 ms
with a cage); the file's bytes are the same.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import weakref
import zipfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import __version__
from .atomic import atomic_write, start_writeback
from .limits import InputError, check_npy_header, json_loads
from .model import Cage, Clip, Obstacles, Scene, SceneError, SpatialInteractions, TemporalInteractions
from .validate import validate

FORMAT_NAME = "crowdcage-scene"
#: 2: a cage keeps where its points were when it was made (``Cage.rest``) instead of
#: their mean value coordinates, which are computed again on load (1 is still read).
FORMAT_VERSION = 2
MANIFEST = "manifest.json"
#: A member may expand at most this many times its stored size (CrowdCage stores
#: arrays uncompressed: 1x), so a forged zip cannot make a load decompress gigabytes.
_MAX_EXPANSION = 100
# A fixed timestamp makes the same scene produce the same bytes (diffable sample files).
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
#: Arrays larger than this are written in pieces of this size, the disk set to work on
#: each (:func:`~crowdcage_app.scene.atomic.start_writeback`) while the next is
#: checksummed and copied, so the fsync that ends a save waits less.
WRITEBACK_BYTES = 16 * 2**20
_RECORDS = {cls.__name__: cls for cls in
            (Scene, SpatialInteractions, TemporalInteractions, Obstacles, Clip, Cage)}


class SceneFileError(SceneError):
    """A scene file cannot be read or written; the message names the file and the field."""


# -- encoding -------------------------------------------------------------------------
def _encode(value: Any, path: str, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(value, np.ndarray):
        name = f"arrays/{path}.npy"
        arrays[name] = value
        return {"$array": name}
    if dataclasses.is_dataclass(value):
        return {"$record": type(value).__name__, "fields": {
            f.name: _encode(getattr(value, f.name), f"{path}.{f.name}" if path else f.name, arrays)
            for f in dataclasses.fields(value)}}
    if isinstance(value, (list, tuple)):
        return [_encode(v, f"{path}.{k}", arrays) for k, v in enumerate(value)]
    if isinstance(value, dict):
        return {str(k): _encode(v, f"{path}.{k}", arrays) for k, v in value.items()}
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return value


def _decode(value: Any, where: str, read_array) -> Any:
    if isinstance(value, dict) and "$array" in value:
        if not isinstance(value["$array"], str):
            raise SceneFileError(f"{where}: array reference {value['$array']!r} is not a name")
        return read_array(value["$array"], where)
    if isinstance(value, dict) and "$record" in value:
        cls = _RECORDS.get(value["$record"]) if isinstance(value["$record"], str) else None
        if cls is None or not isinstance(value.get("fields"), dict):
            raise SceneFileError(f"{where}: unknown record type {value.get('$record')!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        fields = value["fields"]
        unknown = sorted(set(fields) - known)
        if unknown:
            raise SceneFileError(f"{where}: unknown field {unknown[0]!r} in {cls.__name__}")
        kwargs = {k: _decode(v, f"{where}.{k}" if where else k, read_array) for k, v in fields.items()}
        try:
            return cls(**kwargs)
        except SceneError:
            raise
        except (TypeError, ValueError, IndexError, AttributeError) as exc:  # a field missing
            raise SceneFileError(f"{where or 'scene'}: {exc}") from None
    if isinstance(value, list):
        return [_decode(v, f"{where}[{k}]", read_array) for k, v in enumerate(value)]
    if isinstance(value, dict):
        return {k: _decode(v, f"{where}.{k}", read_array) for k, v in value.items()}
    return value


# -- saving ---------------------------------------------------------------------------
def save_scene(scene: Scene, path: str | os.PathLike) -> None:
    """Write ``scene`` to ``path`` atomically (validated first; nothing written if invalid).

    Raises
    ------
    SceneError
        The scene is invalid (nothing is written).
    SceneFileError
        The file cannot be written; the previous file at ``path`` is unchanged.
    """
    # Coordinates left out of the file are not worth checking (a load derives them).
    validate(scene, derived={c.id for c in scene.cages if _derivable(c)})
    arrays: dict[str, np.ndarray] = {}
    stored = dataclasses.replace(scene, cages=[_for_file(c) for c in scene.cages])
    manifest = {"format": FORMAT_NAME, "version": FORMAT_VERSION,
                "written_by": f"crowdcage {__version__}", "scene": _encode(stored, "", arrays)}
    atomic_write(path, lambda fh: _write_zip(fh, manifest, arrays), SceneFileError)


def _derivable(cage: Cage) -> bool:
    """Whether ``mean_value_coordinates(cage.rest, cage.boundary)`` gives ``cage.mvc``
    bit for bit: the cage knows its points' rest locations, and its scale is 1 (the
    coordinates were computed on the locations divided by it)."""
    scale = cage.params.get("scale", [1.0, 1.0]) if isinstance(cage.params, dict) else None
    return (len(cage.point_indices) > 0 and len(cage.rest) == len(cage.point_indices)
            and list(map(float, scale)) == [1.0, 1.0])


def _for_file(cage: Cage) -> Cage:
    """The cage as the file keeps it: without ``mvc`` where it can be derived (and then
    without ``padding`` when it is 1 everywhere), and its ``point_indices`` as runs
    ``(r, 2)`` of (first, count) where that is shorter (the enclosed points are runs of
    consecutive frames).  Made once per cage (a value, never changed once built)."""
    stored = _file_forms.get(cage)
    if stored is None:
        stored = _file_form(cage)
        if stored is not cage:          # the cage itself as its value would never go
            _file_forms[cage] = stored
    return stored


#: The file form of each cage saved so far.
_file_forms: "weakref.WeakKeyDictionary[Cage, Cage]" = weakref.WeakKeyDictionary()


def _file_form(cage: Cage) -> Cage:
    if _derivable(cage):
        cage = dataclasses.replace(cage, mvc=np.zeros((0, cage.mvc.shape[1])))
        # The padding follows from the rest locations and the run depths; without
        # depths (no offsets when it was made) it is 1 everywhere.
        if len(cage.padding_depths) or (cage.padding == 1.0).all():
            cage = dataclasses.replace(cage, padding=np.zeros(0))
    index = cage.point_indices
    if len(index):
        breaks = np.flatnonzero(np.diff(index) != 1) + 1
        first = index[np.r_[0, breaks]]
        counts = np.diff(np.r_[0, breaks, len(index)])
        if 2 * len(first) < len(index):
            cage = dataclasses.replace(cage, point_indices=np.stack([first, counts], axis=1))
    return cage


def _from_file(cage: Any, source: Path, offsets: Any) -> Any:
    """A cage read from a file: its point runs expanded, its ``mvc`` derived again when
    the file left it out."""
    if not isinstance(cage, Cage):
        return cage
    runs = cage.point_indices
    if isinstance(runs, np.ndarray) and runs.ndim == 2 and runs.shape[1] == 2:
        counts = runs[:, 1]
        # Checked before anything is allocated: one index for each rest location.
        k = max(len(cage.rest), len(cage.padding), len(cage.mvc))
        if runs.dtype != np.int64 or (counts < 1).any() or int(counts.sum()) != k:
            raise SceneFileError(f"{source}: cage {cage.id!r}: point runs do not match its "
                                 f"{k} enclosed points")
        starts = np.repeat(runs[:, 0] - (np.cumsum(counts) - counts), counts)
        cage = dataclasses.replace(cage, point_indices=starts + np.arange(len(starts)))
    if len(cage.mvc) or not len(cage.point_indices):
        return cage
    if not _derivable(cage) or cage.mvc.ndim != 2:
        raise SceneFileError(f"{source}: cage {cage.id!r} has neither coordinates nor the "
                             f"rest locations of its {len(cage.point_indices)} points")
    # Derived data: the geometry layer computes it (imported here, not at the top, as
    # the model layer does not depend on it otherwise).
    from ..geometry.mvc import mean_value_coordinates

    from ..geometry.padding import run_padding

    padding = cage.padding
    if not len(padding):
        padding = (run_padding(cage.rest, np.asarray(offsets, dtype=np.int64),
                               cage.point_indices, cage.padding_depths)
                   if len(cage.padding_depths) else np.ones(len(cage.point_indices)))
    return dataclasses.replace(cage, mvc=mean_value_coordinates(cage.rest, cage.boundary),
                               padding=padding)


def _write_zip(fh, manifest: dict, arrays: dict[str, np.ndarray]) -> None:
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        zf.writestr(zipfile.ZipInfo(MANIFEST, _ZIP_DATE),
                    json.dumps(manifest, indent=1, allow_nan=False))
        for name, arr in arrays.items():
            with zf.open(zipfile.ZipInfo(name, _ZIP_DATE), "w", force_zip64=True) as out:
                _write_npy(out, arr, lambda: start_writeback(fh))


def _write_npy(out, arr: np.ndarray, written: Callable[[], None] | None = None) -> None:
    """``arr`` in ``.npy`` form, the bytes ``np.save`` writes: its header, then its data
    straight from the array's own memory (``write_array`` copies it in 16 MiB pieces
    into a stream that is not a file), in one write, or when ``written`` is given and
    the data are larger than :data:`WRITEBACK_BYTES`, in pieces of that size with a
    call of ``written()`` after each."""
    arr = np.ascontiguousarray(arr)
    np.lib.format.write_array_header_1_0(out, np.lib.format.header_data_from_array_1_0(arr))
    data = memoryview(arr.reshape(-1).view(np.uint8))
    if written is None or len(data) <= WRITEBACK_BYTES:
        out.write(data)
        return
    for start in range(0, len(data), WRITEBACK_BYTES):
        out.write(data[start:start + WRITEBACK_BYTES])
        written()


# -- loading --------------------------------------------------------------------------
def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a scene file.

    Raises
    ------
    SceneFileError
        Missing, unreadable, truncated or foreign file, or a newer format version.
    SceneError
        The file is readable but its data break the model (names field and character).
    """
    source = Path(path)
    try:
        data = source.read_bytes()
    except OSError as exc:
        raise SceneFileError(f"cannot read {source}: {exc.strerror or exc}") from None
    if not data:
        raise SceneFileError(f"{source} is empty, not a CrowdCage scene")
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError, EOFError, OSError):   # a forged directory too
        raise SceneFileError(f"{source} is not a CrowdCage scene (not a zip archive, "
                             f"or truncated)") from None
    with zf:
        manifest = _read_manifest(zf, source)

        def read_array(name: Any, where: str) -> np.ndarray:
            what = f"{source}: array {name!r} for {where}"
            try:
                info = zf.getinfo(str(name))
                if info.file_size > _MAX_EXPANSION * max(info.compress_size, 1) + 2**20:
                    raise SceneFileError(f"{what} expands {info.compress_size:,} bytes to "
                                         f"{info.file_size:,}: not a file CrowdCage wrote")
                with zf.open(info) as fh:
                    check_npy_header(fh, info.file_size, what)
                with zf.open(info) as fh:
                    return np.lib.format.read_array(fh, allow_pickle=False)
            except KeyError:
                raise SceneFileError(f"{what} is missing") from None
            except SceneFileError:
                raise
            except InputError as exc:
                raise SceneFileError(str(exc)) from None
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
                raise SceneFileError(f"{what} is damaged ({exc})") from None

        scene = _decode(manifest["scene"], "", read_array)
    if not isinstance(scene, Scene):
        raise SceneFileError(f"{source}: the manifest does not hold a scene")
    try:
        scene.cages = [_from_file(c, source, scene.offsets) for c in scene.cages]
        return validate(scene)
    except SceneError as exc:
        raise SceneFileError(f"{source}: {exc}") from None
    except (TypeError, ValueError, IndexError, AttributeError) as exc:
        # Arrays of a shape or kind the checks did not foresee (a 0-d points array):
        # still one line, naming the file.
        raise SceneFileError(f"{source}: malformed scene data ({type(exc).__name__}: {exc})") \
            from None


def _read_manifest(zf: zipfile.ZipFile, source: Path) -> dict:
    try:
        raw = zf.read(MANIFEST)
    except KeyError:
        raise SceneFileError(f"{source} is not a CrowdCage scene (no {MANIFEST})") from None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise SceneFileError(f"{source} is damaged ({exc})") from None
    try:
        manifest = json_loads(raw, f"{source}: {MANIFEST}")
    except InputError as exc:
        raise SceneFileError(str(exc)) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SceneFileError(f"{source}: {MANIFEST} is not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise SceneFileError(f"{source} is not a CrowdCage scene (format is "
                             f"{manifest.get('format') if isinstance(manifest, dict) else None!r})")
    version = manifest.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise SceneFileError(f"{source}: invalid format version {version!r}")
    if version > FORMAT_VERSION:
        raise SceneFileError(
            f"{source} was saved in scene format {version} by a newer CrowdCage "
            f"({manifest.get('written_by', 'unknown')}); this version ({__version__}) reads "
            f"format {FORMAT_VERSION} and older: update CrowdCage to open it")
    if "scene" not in manifest:
        raise SceneFileError(f"{source}: {MANIFEST} has no 'scene' entry")
    return manifest
