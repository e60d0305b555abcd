"""Import pedestrian trajectories from text files into a :class:`Scene`.

Formats (:data:`FORMATS`)
-------------------------
``obsmat``
    ETH/UCY, 8 whitespace columns ``frame id x z y vx vz vy``, metres; position is
    ``(x, y)`` = columns 2 and 4.  Default ``dt`` 0.4 s per annotation step.
``trajnet``
    Social-GAN / Trajnet, ``frame id x y`` (TAB or any whitespace), metres, 0.4 s.
``hermes``
    Juelich HERMES, ``id frame x y z``, centimetres (divided by 100, ``z`` dropped),
    16 fps: default ``dt`` 1/16 s.
``jupedsim``
    A JuPedSim run's SQLite trajectory file (:mod:`.jupedsim_import`), detected by its
    SQLite header: positions as stored, ``frame / fps`` seconds, the walkable area's
    holes and outline as obstacles.
``usd``
    A USD stage (:mod:`.usd_import`), detected by its suffix (``.usda``, ``.usdc``,
    ``.usd``) or header (``#usda``, ``PXR-USDC``): each SkelRoot and each moving
    transform is a character at ``time code / timeCodesPerSecond`` seconds, and a
    skeleton's animation comes back as a clip.
``csv``
    The export format of :mod:`.csv_export`: a header naming at least
    ``character,frame,time,x,y`` (any order), then one row per point; ``time`` is used
    as is, ``frame`` only orders a character's rows.

Line ends may be LF or CRLF; empty lines are skipped.  ``auto`` detection picks jupedsim
for an SQLite file, usd for a USD name or header, csv for a ``.csv`` name or a first line
starting with ``character``, otherwise counts the whitespace columns of the first
non-empty line: 8 obsmat, 5 hermes, 4 trajnet.

Rules (each one that applies adds a line to :attr:`ImportResult.warnings`)
--------------------------------------------------------------------------
* Positions are kept exactly as written (parsed with ``float``); the only change is
  hermes' division by 100.  Ids and frame numbers must be integers (``1.0`` is fine,
  ``1.5`` is an error) within +-2**53.
* Text formats: rows are sorted by (id, frame) and characters by id, named
  ``str(id)``.  csv: characters keep the order of first appearance, rows are sorted
  by frame within a character.
* A row equal in every column to an earlier row is dropped.  A row with the id and
  frame of an earlier row but other values: text formats keep the earlier row; in
  csv it is an error, as is a time that does not increase along a character.
* Frame step: the most common positive frame difference between consecutive rows of
  one id (ties: the smallest).  Time is ``(frame - first frame in the file) / step
  * dt``, so a dataset filmed at another rate (seq_eth: step 6) still gets ``dt`` per
  annotation step.  Every character gets ``fps = 1 / dt``.
* A track whose frames jump by more than ``max_gap_steps`` steps is split: the first
  piece keeps the id, later pieces get fresh ids above the largest id in the file and
  names like ``"12.2"``; they follow their first piece.  Shorter gaps and frame
  differences that are not a multiple of the step are reported, not changed.  csv
  tracks are never split (their times are explicit).
* Single-frame tracks are kept (they have a zero tangent and take no group
  interactions).
* Groups (a file with one group of ids per line; empty lines and one-id lines are
  ignored): for obsmat, ``groups.txt`` or ``<prefix>_groups.txt`` beside
  ``<prefix>_obsmat.txt`` is used when no groups file is given.  Every pair of members
  (every piece of a split id) gets a spatial interaction (eq. 1) at each reference
  time where both are present within ``group_max_distance`` metres, keeping the first
  such time in each ``group_interval``-second window of reference time.  Times where
  either tangent is zero are skipped and counted; ids not in the data are reported.

Every error is a :class:`TrajectoryImportError` (a :class:`SceneError`) with a one-line
message naming the file and, where there is one, the line.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .csv_export import CSV_COLUMNS, MAX_LABEL
from .jupedsim_import import is_sqlite, read_jupedsim
from .model import Scene, SceneError, SpatialInteractions
from .paths import interaction_coordinates, tangents
from .usd_import import is_usd, read_usd
from .validate import validate

FORMATS = ("obsmat", "trajnet", "hermes", "csv", "jupedsim", "usd")
DEFAULT_MAX_GAP_STEPS = 10
DEFAULT_GROUP_MAX_DISTANCE = 3.0  # metres
DEFAULT_GROUP_INTERVAL = 1.0  # seconds
# Ids and frames go through float64; beyond 2**53 not every integer is representable.
_MAX_INTEGER = 2.0 ** 53
# How many ids a warning lists before "...".
_LIST_LIMIT = 8


class TrajectoryImportError(SceneError):
    """A trajectory file cannot be imported; the message names the file and line."""


@dataclass
class ImportResult:
    """A validated scene and the notes on what the import changed or assumed.

    Attributes
    ----------
    scene : Scene
        ``metadata`` holds ``source`` (file name), ``format``, ``dt``,
        ``frame_step``, ``groups`` (file name or None) and ``import_warnings``.
    warnings : list of str
        One line per rule that applied, the same list as in the metadata.
    """

    scene: Scene
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class _Layout:
    """Where a whitespace text format keeps what, and its units."""

    columns: int
    frame: int
    ident: int
    x: int
    y: int
    dt: float
    divisor: float = 1.0  # source units per metre


_LAYOUTS = {
    "obsmat": _Layout(columns=8, frame=0, ident=1, x=2, y=4, dt=0.4),
    "trajnet": _Layout(columns=4, frame=0, ident=1, x=2, y=3, dt=0.4),
    "hermes": _Layout(columns=5, frame=1, ident=0, x=2, y=3, dt=1.0 / 16.0, divisor=100.0),
}
_BY_COLUMNS = {layout.columns: name for name, layout in _LAYOUTS.items()}


@dataclass
class _Tracks:
    """Parsed rows grouped into tracks, before ids and names are assigned.

    Tracks of one source id (pieces of a split track) are adjacent.

    Attributes
    ----------
    source_ids : (N,) int64
    offsets : (N + 1,) int64
    points : (P, 2) float64
    times : (P,) float64
    names : list of str, optional
        Labels of a csv's characters; their ids are then ``0..N-1``.
    """

    source_ids: np.ndarray
    offsets: np.ndarray
    points: np.ndarray
    times: np.ndarray
    names: list[str] | None = None     # csv labels, one per track


# -- public API -----------------------------------------------------------------------
def detect_format(path: str | os.PathLike) -> str:
    """The format of ``path`` by the rules in the module docstring.

    Raises
    ------
    TrajectoryImportError
        The file cannot be read, is empty, or matches no format.
    """
    if is_sqlite(Path(path)):
        return "jupedsim"
    if is_usd(Path(path)):
        return "usd"
    return _detect(str(path), Path(path), _read_text(Path(path), str(path)))


def import_trajectories(path: str | os.PathLike, format: str = "auto", dt: float | None = None,
                        groups: str | os.PathLike | None = None, *,
                        max_gap_steps: float = DEFAULT_MAX_GAP_STEPS,
                        group_max_distance: float = DEFAULT_GROUP_MAX_DISTANCE,
                        group_interval: float = DEFAULT_GROUP_INTERVAL,
                        auto_groups: bool = True) -> ImportResult:
    """Read a trajectory file into a validated scene.

    Parameters
    ----------
    path : path-like
    format : {"auto", "obsmat", "trajnet", "hermes", "csv", "jupedsim", "usd"}
    dt : float, optional
        Seconds per frame step; defaults per format (0.4, 0.4, 1/16).  For csv it
        only sets ``fps`` (default: the median time step in the file).
    groups : path-like, optional
        Groups file; for obsmat one beside the source is used when this is None
        and ``auto_groups`` is true.
    max_gap_steps : float
        Split a track where its frames jump by more than this many steps.
    group_max_distance : float
        Metres; members farther apart at a time get no interaction there.
    group_interval : float
        Seconds; at most one interaction per member pair in each window of this
        length (0 keeps every shared time).
    auto_groups : bool
        Look for a groups file beside an obsmat source.

    Returns
    -------
    ImportResult

    Raises
    ------
    TrajectoryImportError
        Unknown format, bad parameter, unreadable or malformed file (see module
        docstring); the message is one line naming the file.
    """
    label = str(path)
    source = Path(path)
    if format != "auto" and format not in FORMATS:
        raise TrajectoryImportError(
            f"unknown format {format!r}: choose auto, {', '.join(FORMATS)}")
    for name, value in (("dt", dt), ("max_gap_steps", max_gap_steps),
                        ("group_max_distance", group_max_distance)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise TrajectoryImportError(f"{name} must be a finite number > 0, got {value!r}")
    if not (np.isfinite(group_interval) and group_interval >= 0):
        raise TrajectoryImportError(f"group_interval must be a finite number >= 0, "
                                    f"got {group_interval!r}")
    if format == "jupedsim" or (format == "auto" and is_sqlite(source)):
        return _import_jupedsim(source, groups)
    if format == "usd" or (format == "auto" and is_usd(source)):
        return _import_usd(source, groups, dt)
    text = _read_text(source, label)
    fmt = _detect(label, source, text) if format == "auto" else format
    warnings: list[str] = []
    if fmt == "csv":
        tracks, dt = _read_csv(label, text, dt, warnings)
        frame_step = 1
    else:
        layout = _LAYOUTS[fmt]
        dt = layout.dt if dt is None else float(dt)
        tracks, frame_step = _read_table(label, text, fmt, layout, dt, max_gap_steps, warnings)
    scene = _make_scene(tracks, dt, warnings)
    groups_path = _groups_path(source, fmt, groups, auto_groups, warnings)
    if groups_path is not None:
        scene.spatial = _group_interactions(scene, tracks.source_ids, groups_path,
                                            group_max_distance, group_interval, warnings)
    scene.metadata = {"source": source.name, "format": fmt, "dt": float(dt),
                      "frame_step": int(frame_step),
                      "groups": groups_path.name if groups_path is not None else None,
                      "import_warnings": list(warnings)}
    return ImportResult(validate(scene), warnings)


def _import_jupedsim(source: Path, groups: str | os.PathLike | None) -> ImportResult:
    """A JuPedSim run (:mod:`.jupedsim_import`), validated, with the usual metadata."""
    if groups is not None:
        raise TrajectoryImportError(f"{source}: a JuPedSim run takes no groups file")
    scene, warnings = read_jupedsim(source)
    scene.metadata = {"source": source.name, "format": "jupedsim",
                      "dt": 1.0 / scene.metadata["fps"], "frame_step": 1, "groups": None,
                      "walkable": scene.metadata["walkable"], "import_warnings": list(warnings)}
    return ImportResult(validate(scene), warnings)


def _import_usd(source: Path, groups: str | os.PathLike | None, dt: float | None) -> ImportResult:
    """A USD stage (:mod:`.usd_import`), validated, with the usual metadata."""
    for option, value in (("groups file", groups), ("dt", dt)):
        if value is not None:
            raise TrajectoryImportError(f"{source}: a USD stage takes no {option} (its time "
                                        f"codes and prims say everything)")
    scene, warnings = read_usd(source)
    stage = scene.metadata
    scene.metadata = {"source": source.name, "format": "usd",
                      "dt": 1.0 / stage["time_codes_per_second"], "frame_step": 1,
                      "groups": None, **stage, "import_warnings": list(warnings)}
    return ImportResult(validate(scene), warnings)


# -- reading and splitting text -------------------------------------------------------
def _read_text(source: Path, label: str, allow_empty: bool = False) -> str:
    """The decoded text of ``source``; ``label`` names it in messages."""
    try:
        data = source.read_bytes()
    except OSError as exc:
        raise TrajectoryImportError(f"cannot read {label}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrajectoryImportError(
            f"{label} is not a text file (invalid UTF-8 at byte {exc.start})") from None
    if "\x00" in text:
        raise TrajectoryImportError(f"{label} is not a text file (it contains NUL bytes)")
    if not allow_empty and not text.strip():
        raise TrajectoryImportError(f"{label} is empty")
    return text


def _detect(label: str, source: Path, text: str) -> str:
    first = next(line for line in text.split("\n") if line.strip())
    if source.suffix.lower() == ".csv" or first.lstrip().startswith("character"):
        return "csv"
    columns = len(first.split())
    if columns in _BY_COLUMNS:
        return _BY_COLUMNS[columns]
    known = ", ".join(f"{n} ({name})" for n, name in sorted(_BY_COLUMNS.items(), reverse=True))
    raise TrajectoryImportError(
        f"{label}: cannot tell the format: the first line has {_count(columns, 'column')}; expected "
        f"{known} or a csv header starting with 'character'; name the format explicitly")


def _parse_table(label: str, lines: list[str], first_line: int, columns: int, sep: str | None,
                 what: str, usecols: list[int] | None = None, text_column: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Parse non-empty ``lines`` into floats.

    Parameters
    ----------
    lines : list of str
        Line ``k`` is line number ``first_line + k`` of the file.
    columns : int
        Every non-empty line must have this many fields.
    sep : str or None
        Field separator, None for any whitespace.
    what : str
        Format name for messages.
    usecols : list of int, optional
        Parse only these columns, in this order (the others may hold anything);
        default all.
    text_column : int, optional
        Also return this column's fields as text, stripped.

    Returns
    -------
    values : (R, U) float64
        ``U`` is ``len(usecols)``, or ``columns``.
    line_numbers : (R,) int64
        File line number of each row, for messages.
    text : list of str
        ``R`` fields of ``text_column`` (empty without one).
    """
    rows = [line.split(sep) if line.strip() else [] for line in lines]
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    filled = np.flatnonzero(counts)
    if len(filled) == 0:
        raise TrajectoryImportError(f"{label}: no data rows")
    ragged = filled[counts[filled] != columns]
    if len(ragged):
        k = int(ragged[0])
        raise TrajectoryImportError(f"{label} line {first_line + k}: expected {columns} "
                                    f"columns ({what}), got {int(counts[k])}")
    text = [] if text_column is None else [row[text_column].strip() for row in rows if row]
    picked = list(range(columns)) if usecols is None else usecols
    if usecols is not None:
        rows = [[row[c] for c in picked] if row else [] for row in rows]
    tokens = itertools.chain.from_iterable(rows)
    try:
        # Python's float() is correctly rounded, so positions are the source's decimals.
        values = np.fromiter(map(float, tokens), dtype=np.float64, count=len(filled) * len(picked))
    except ValueError:
        raise _bad_token(label, rows, first_line, picked) from None
    return values.reshape(len(filled), len(picked)), filled + first_line, text


def _bad_token(label: str, rows: list[list[str]], first_line: int,
               columns: list[int]) -> TrajectoryImportError:
    """The error for the first field ``float`` refuses (only runs on bad input).

    ``rows[k][m]`` is line ``first_line + k``, file column ``columns[m]``.
    """
    for k, row in enumerate(rows):
        for column, token in zip(columns, row):
            try:
                float(token)
            except ValueError:
                return TrajectoryImportError(
                    f"{label} line {first_line + k}, column {column + 1}: "
                    f"{token.strip()[:40]!r} is not a number")
    return TrajectoryImportError(f"{label}: a field is not a number")


def _require_finite(label: str, values: np.ndarray, line_numbers: np.ndarray,
                    columns: dict[str, int]) -> None:
    """Raise naming the first row whose used columns hold NaN or inf."""
    used = values[:, list(columns.values())]
    bad = np.flatnonzero(~np.isfinite(used).all(axis=1))
    if len(bad):
        r = int(bad[0])
        name, column = next((n, c) for n, c in columns.items() if not np.isfinite(values[r, c]))
        raise TrajectoryImportError(
            f"{label} line {int(line_numbers[r])}: {name} is {float(values[r, column])!r}, "
            f"must be a finite number")


def _integers(label: str, values: np.ndarray, line_numbers: np.ndarray, what: str) -> np.ndarray:
    """``values`` as int64, raising for the first non-integer or too-large one."""
    bad = np.flatnonzero((values != np.round(values)) | (np.abs(values) > _MAX_INTEGER))
    if len(bad):
        r = int(bad[0])
        raise TrajectoryImportError(f"{label} line {int(line_numbers[r])}: {what} "
                                    f"{float(values[r])!r} is not an integer (within +-2**53)")
    return values.astype(np.int64)


def _listing(items) -> str:
    """``"3, 7, 12"``, cut to :data:`_LIST_LIMIT` items and ``", ..."``."""
    items = [str(item) for item in items]
    return ", ".join(items[:_LIST_LIMIT]) + (", ..." if len(items) > _LIST_LIMIT else "")


def _count(n: int, noun: str) -> str:
    """``"1 row"``, ``"3 rows"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


# -- sorting, duplicates, tracks ------------------------------------------------------
def _sorted_unique_rows(label: str, owner: np.ndarray, frame: np.ndarray, ident: np.ndarray,
                        values: np.ndarray, line_numbers: np.ndarray, id_name: str,
                        conflicts_are_errors: bool, warnings: list[str]) -> np.ndarray:
    """Sort rows by (owner, frame) and drop repeated keys.

    Parameters
    ----------
    owner, frame : (R,) int64
        Sort keys: ``owner`` is the id (text formats) or the rank of the id's first
        appearance (csv).
    ident : (R,) int64 or object
        The ids (or csv labels), for messages.
    values : (R, C) float64
        Whole rows, to tell exact duplicates from conflicting ones.
    id_name : str
        What the id is called in messages ("id", "character").
    conflicts_are_errors : bool
        Raise for a repeated key with other values instead of warning.

    Returns
    -------
    (R',) int64
        Indices of the kept rows in sorted order; a repeated key keeps its
        earliest row in the file (``lexsort`` is stable).
    """
    order = np.lexsort((frame, owner))
    o, f, v = owner[order], frame[order], values[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = (o[1:] != o[:-1]) | (f[1:] != f[:-1])
    # Compare every repeat with the first row of its key, not just its predecessor.
    head = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
    same = (v == v[head]).all(axis=1)
    exact = np.flatnonzero(~first & same)
    clash = np.flatnonzero(~first & ~same)
    if len(clash):
        r = int(clash[0])
        where = (f"line {int(line_numbers[order[r]])} has the {id_name} and frame "
                 f"({ident[order[r]]}, {int(f[r])}) of line "
                 f"{int(line_numbers[order[head[r]]])} with other values")
        if conflicts_are_errors:
            raise TrajectoryImportError(f"{label} {where}")
        warnings.append(f"kept the earlier row for {_count(len(clash), 'row')} repeating the "
                        f"{id_name} and frame of an earlier row with other values (first: {where})")
    if len(exact):
        warnings.append(f"dropped {_count(len(exact), 'exact duplicate row')} (first: line "
                        f"{int(line_numbers[order[exact[0]]])})")
    return order[first]


def _read_table(label: str, text: str, fmt: str, layout: _Layout, dt: float,
                max_gap_steps: float, warnings: list[str]) -> tuple[_Tracks, int]:
    """Tracks of a whitespace text format, and its inferred frame step."""
    values, line_numbers, _ = _parse_table(label, text.split("\n"), 1, layout.columns, None, fmt)
    _require_finite(label, values, line_numbers, {"frame": layout.frame, "id": layout.ident,
                                                  "x": layout.x, "y": layout.y})
    ident = _integers(label, values[:, layout.ident], line_numbers, "id")
    frame = _integers(label, values[:, layout.frame], line_numbers, "frame")
    rows = _sorted_unique_rows(label, ident, frame, ident, values, line_numbers, "id",
                               False, warnings)
    ident, frame = ident[rows], frame[rows]
    same_id = ident[1:] == ident[:-1]
    jumps = frame[1:] - frame[:-1]
    within = jumps[same_id]
    if len(within):
        steps, counts = np.unique(within, return_counts=True)
        step = int(steps[np.argmax(counts)])
    else:
        step = 1
        warnings.append("no id has two frames: assumed a frame step of 1")
    split = same_id & (jumps > max_gap_steps * step)
    starts = np.concatenate([[0], np.flatnonzero(~same_id | split) + 1])
    offsets = np.append(starts, len(rows)).astype(np.int64)
    if split.any():
        split_ids = np.unique(ident[1:][split])
        warnings.append(
            f"split {_count(len(split_ids), 'track')} at gaps longer than {max_gap_steps:g} steps "
            f"into {len(split_ids) + int(split.sum())} characters (ids {_listing(split_ids)}); "
            f"later pieces are named like '{int(split_ids[0])}.2' and get new ids above "
            f"{int(ident.max())}")
    short = same_id & ~split & (jumps > step)
    if short.any():
        short_ids = np.unique(ident[1:][short])
        warnings.append(
            f"kept {_count(len(short_ids), 'track')} with gaps of up to "
            f"{int(jumps[short].max()) / step:g} steps in one piece (ids {_listing(short_ids)})")
    irregular = same_id & (jumps % step != 0)
    if irregular.any():
        warnings.append(
            f"{_count(int(irregular.sum()), 'frame difference')} within tracks not a multiple "
            f"of the frame step {step} (ids {_listing(np.unique(ident[1:][irregular]))}): "
            f"those times fall between annotation steps")
    kept = values[rows]
    # Dividing by exactly 1.0 leaves a float unchanged, so metres stay bit-exact.
    points = np.stack([kept[:, layout.x], kept[:, layout.y]], axis=1) / layout.divisor
    times = (frame - frame.min()) / step * dt
    return _Tracks(ident[starts], offsets, points, times), step


def _read_csv(label: str, text: str, dt: float | None,
              warnings: list[str]) -> tuple[_Tracks, float]:
    """Tracks of a csv file, and the ``dt`` its characters' fps is based on."""
    lines = text.split("\n")
    h = next(k for k, line in enumerate(lines) if line.strip())
    header = [name.strip() for name in lines[h].split(",")]
    for name in CSV_COLUMNS:
        if header.count(name) != 1:
            problem = "is missing" if name not in header else "appears more than once"
            raise TrajectoryImportError(f"{label} line {h + 1}: column {name!r} {problem} "
                                        f"(the header needs {','.join(CSV_COLUMNS)})")
    extra = [name for name in header if name not in CSV_COLUMNS]
    if extra:
        warnings.append(f"ignored csv columns {', '.join(map(repr, extra))}")
    numeric = [header.index(name) for name in CSV_COLUMNS[1:]]
    numbers, line_numbers, cells = _parse_table(label, lines[h + 1:], h + 2, len(header), ",",
                                                "csv", numeric, header.index("character"))
    labels = _labels(label, cells, line_numbers)
    if labels is None:
        character = np.fromiter(map(float, cells), dtype=np.float64, count=len(cells))
    else:
        # Labels are characters by first appearance; the rank stands in for an id.
        _, first_row, inverse = np.unique(np.array(cells, dtype=object), return_index=True,
                                          return_inverse=True)
        character = np.argsort(np.argsort(first_row))[inverse].astype(np.float64)
    values = np.column_stack([character, numbers])
    col = {name: k for k, name in enumerate(CSV_COLUMNS)}
    _require_finite(label, values, line_numbers, col)
    ident = _integers(label, values[:, col["character"]], line_numbers, "character")
    frame = _integers(label, values[:, col["frame"]], line_numbers, "frame")
    _, first_row, inverse = np.unique(ident, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first_row))[inverse]
    shown = ident if labels is None else np.array(cells, dtype=object)
    rows = _sorted_unique_rows(label, rank, frame, shown, values, line_numbers, "character",
                               True, warnings)
    ident, times = ident[rows], values[rows, col["time"]]
    same = ident[1:] == ident[:-1]
    late = np.flatnonzero(same & (times[1:] <= times[:-1]))
    if len(late):
        r = int(late[0])
        raise TrajectoryImportError(
            f"{label} line {int(line_numbers[rows[r + 1]])}: time {float(times[r + 1])!r} of "
            f"character {shown[rows[r]]} does not come after {float(times[r])!r} (line "
            f"{int(line_numbers[rows[r]])}); times must increase with the frame")
    starts = np.concatenate([[0], np.flatnonzero(~same) + 1])
    if dt is None:
        with np.errstate(over="ignore"):  # steps between extreme times may overflow to inf
            steps = np.diff(times)[same]
        dt = float(np.median(steps)) if len(steps) else np.nan
        # fps = 1 / dt must be a finite positive number for the scene to validate.
        if not (np.isfinite(dt) and np.isfinite(1.0 / dt)):
            warnings.append("cannot derive a frame rate from the times (no character has two "
                            "frames, or the steps are extreme): assumed 1 frame per second")
            dt = 1.0
    points = values[rows][:, [col["x"], col["y"]]]
    names = None
    if labels is not None:
        names = [cells[r] for r in rows[starts].tolist()]
        warnings.append(f"the character column holds labels: they became the names of the "
                        f"{_count(len(names), 'character')}, with ids 0..{len(names) - 1} in "
                        f"order of first appearance")
    return _Tracks(ident[starts], np.append(starts, len(rows)).astype(np.int64), points,
                   times, names), float(dt)


def _labels(label: str, cells: list[str], line_numbers: np.ndarray) -> list[str] | None:
    """``cells`` when the character column holds labels (a field that is not a number),
    None when it holds numbers (ids, checked as before)."""
    try:
        for cell in cells:
            float(cell)
        return None
    except ValueError:
        pass
    for r, cell in enumerate(cells):
        if not cell or len(cell) > MAX_LABEL:
            raise TrajectoryImportError(
                f"{label} line {int(line_numbers[r])}: character label {cell[:40]!r} must have "
                f"1..{MAX_LABEL} characters")
    return cells


def _make_scene(tracks: _Tracks, dt: float, warnings: list[str]) -> Scene:
    """Assign ids and names (fresh ids for later pieces of split tracks)."""
    source = tracks.source_ids
    n = len(source)
    index = np.arange(n)
    first_piece = np.ones(n, dtype=bool)
    first_piece[1:] = source[1:] != source[:-1]
    piece = index - np.maximum.accumulate(np.where(first_piece, index, 0)) + 1
    ids = source.copy()
    ids[~first_piece] = source.max() + 1 + np.arange(int((~first_piece).sum()))
    names = [str(s) if p == 1 else f"{s}.{p}" for s, p in zip(source.tolist(), piece.tolist())]
    if tracks.names is not None:
        names = list(tracks.names)
    single = np.flatnonzero(np.diff(tracks.offsets) == 1)
    if len(single):
        warnings.append(f"kept {_count(len(single), 'single-frame character')} (standing "
                        f"still): {_listing(names[c] for c in single)}")
    return Scene(names=names, ids=ids.astype(np.int64), fps=np.full(n, 1.0 / dt),
                 offsets=tracks.offsets, points=tracks.points, times=tracks.times)


# -- groups ---------------------------------------------------------------------------
def _groups_path(source: Path, fmt: str, groups: str | os.PathLike | None, auto: bool,
                 warnings: list[str]) -> Path | None:
    """The groups file to use: the given one, or one found beside an obsmat source."""
    if groups is not None:
        return Path(groups)
    if fmt != "obsmat" or not auto:
        return None
    names = ["groups.txt"]
    if source.name.endswith("_obsmat.txt"):
        names.insert(0, source.name.removesuffix("_obsmat.txt") + "_groups.txt")
    for name in names:
        candidate = source.with_name(name)
        if candidate.is_file():
            warnings.append(f"groups: using {name} found beside {source.name}")
            return candidate
    return None


def _read_groups(path: Path) -> list[np.ndarray]:
    """Groups of two or more distinct ids, one per line of ``path``."""
    label = str(path)
    lines = _read_text(path, label, allow_empty=True).split("\n")
    groups = []
    for k, line in enumerate(lines, start=1):
        tokens = line.split()
        if not tokens:
            continue
        try:
            values = np.array([float(t) for t in tokens])
        except ValueError:
            raise _bad_token(label, [tokens], k, list(range(len(tokens)))) from None
        members = np.unique(_integers(label, values, np.full(len(values), k), "id"))
        if len(members) > 1:
            groups.append(members)
    return groups


def _group_interactions(scene: Scene, source_ids: np.ndarray, path: Path, max_distance: float,
                        interval: float, warnings: list[str]) -> SpatialInteractions:
    """Spatial interactions between group members (rules in the module docstring)."""
    groups = _read_groups(path)
    characters: dict[int, list[int]] = {}
    for c, s in enumerate(source_ids.tolist()):
        characters.setdefault(s, []).append(c)
    listed = np.unique(np.concatenate(groups)) if groups else np.zeros(0, np.int64)
    missing = [int(g) for g in listed if int(g) not in characters]
    if missing:
        warnings.append(f"groups: ignored {_count(len(missing), 'id')} of {path.name} that "
                        f"are not in the data ({_listing(missing)})")
    pairs = sorted({(a, b) for group in groups
                    for u, v in itertools.combinations(group.tolist(), 2)
                    if u in characters and v in characters
                    for a in characters[u] for b in characters[v]})
    parts = []
    for k, (a, b) in enumerate(pairs):
        _, i, j = np.intersect1d(scene.track(a), scene.track(b), assume_unique=True,
                                 return_indices=True)
        parts.append(np.stack([np.full(len(i), k), np.full(len(i), a), i, np.full(len(i), b), j]))
    pair, a, i, b, j = (np.concatenate(parts, axis=1) if parts
                        else np.zeros((5, 0))).astype(np.int64)
    pa, pb = scene.offsets[a] + i, scene.offsets[b] + j
    near = np.hypot(*(scene.points[pa] - scene.points[pb]).T) <= max_distance
    still = ~tangents(scene.points, scene.offsets).any(axis=1)
    flat = near & (still[pa] | still[pb])
    if flat.any():
        warnings.append(f"groups: skipped {_count(int(flat.sum()), 'shared frame')} where a "
                        f"member's tangent is zero (single frame or standing exactly still)")
    keep = np.flatnonzero(near & ~flat)
    if interval > 0 and len(keep):
        # Candidates are ordered by pair, then time: keep the first of each (pair, window) run.
        window = np.floor(scene.times[pa[keep]] / interval)
        first = np.ones(len(keep), dtype=bool)
        first[1:] = (pair[keep][1:] != pair[keep][:-1]) | (window[1:] != window[:-1])
        keep = keep[first]
    a, i, b, j = a[keep], i[keep], b[keep], j[keep]
    c, d = interaction_coordinates(scene.points, scene.offsets, a, i, b, j)
    warnings.append(f"groups: {_count(len(groups), 'group')} in {path.name} gave "
                    f"{_count(len(a), 'spatial interaction')} between "
                    f"{_count(len(np.unique(pair[keep])), 'pair')} of characters "
                    f"(within {max_distance:g} m, at most one per {interval:g} s)")
    return SpatialInteractions(a=a, i=i, b=b, j=j, c=c, d=d)
