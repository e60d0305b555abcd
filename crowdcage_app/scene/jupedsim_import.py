"""Read a JuPedSim trajectory file (its ``SqliteTrajectoryWriter`` output, version 2).

The file is SQLite: ``trajectory_data (frame, id, pos_x, pos_y, ori_x, ori_y)``,
``metadata (key, value)`` with ``fps``, and ``geometry (hash, wkt)`` holding the walkable
area as WKT.  Each agent ``id`` becomes a character of that id (named ``str(id)``) with
its rows in frame order at ``frame / fps`` seconds, positions as stored; holes of the
walkable area become obstacles, and its outline becomes walls (bands of
:data:`.obstacle_io.WALL` outside each outer edge, :func:`.obstacle_io.walkable_obstacles`),
so that collision avoidance keeps characters inside.  Nothing but the standard library's
``sqlite3`` is needed to read it.

Every error is one line naming the file and what is wrong.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import shapely

from .limits import InputError
from .model import Obstacles, Scene, SceneError
from .obstacle_io import polygon_from_wkt, walkable_obstacles

#: The first bytes of every SQLite 3 file.
SQLITE_HEADER = b"SQLite format 3\x00"
#: The most trajectory rows read (about 1 GB of float64 positions).
MAX_ROWS = 50_000_000


class JuPedSimError(SceneError):
    """A JuPedSim file cannot be read; the message names the file."""


def is_sqlite(path: Path) -> bool:
    """Whether ``path`` starts like an SQLite 3 file."""
    try:
        with open(path, "rb") as fh:
            return fh.read(len(SQLITE_HEADER)) == SQLITE_HEADER
    except OSError:
        return False


def read_jupedsim(path: str | Path) -> tuple[Scene, list[str]]:
    """The crowd of a JuPedSim run.

    Returns
    -------
    scene : Scene
        Not validated yet (positions, times): validate it; ``metadata`` holds ``fps``
        and the ``walkable`` WKT.
    notes : list of str
        What the reader assumed.

    Raises
    ------
    JuPedSimError
    """
    label = str(path)
    if not is_sqlite(Path(path)):
        raise JuPedSimError(f"{label}: not an SQLite file (a JuPedSim run is one)")
    try:
        con = sqlite3.connect(f"file:{Path(path).resolve()}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise JuPedSimError(f"cannot open {label}: {_plain(exc)}") from None
    try:
        return _read(con, label)
    except (sqlite3.Error, UnicodeError) as exc:   # a broken file's text may not decode
        raise JuPedSimError(f"{label}: not a JuPedSim trajectory file ({_plain(exc)})") from None
    finally:
        con.close()


def _plain(exc: Exception) -> str:
    """An SQLite message in one printable line: a broken file's bytes may be quoted in it."""
    return ascii(str(exc))[1:-1][:120]


def _read(con: sqlite3.Connection, label: str) -> tuple[Scene, list[str]]:
    tables = {name for (name,) in con.execute("select name from sqlite_master where type='table'")}
    missing = sorted({"trajectory_data", "metadata"} - tables)
    if missing:
        raise JuPedSimError(f"{label}: no table {missing[0]!r}: not a JuPedSim trajectory file")
    meta = dict(con.execute("select key, value from metadata"))
    try:
        fps = float(meta.get("fps", "nan"))
    except ValueError:
        fps = float("nan")
    if not (np.isfinite(fps) and 0 < fps <= 1e4):
        raise JuPedSimError(f"{label}: metadata fps must be a number in (0, 10000], "
                            f"got {meta.get('fps')!r}")
    (count,) = con.execute("select count(*) from trajectory_data").fetchone()
    if count == 0:
        raise JuPedSimError(f"{label}: the run has no trajectory rows")
    if count > MAX_ROWS:
        raise JuPedSimError(f"{label}: {count} trajectory rows, more than the {MAX_ROWS} "
                            f"allowed")
    rows = con.execute("select id, frame, pos_x, pos_y from trajectory_data order by id, frame")
    data = np.array(rows.fetchall(), dtype=object)
    try:
        ids = np.array(data[:, 0].tolist(), dtype=np.int64)
        frames = np.array(data[:, 1].tolist(), dtype=np.int64)
        points = np.array(data[:, 2:].tolist(), dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise JuPedSimError(f"{label}: trajectory_data holds a value that is not a number "
                            f"(id and frame must be integers, pos_x and pos_y numbers)") from None
    # Positions and times in range, and times increasing (no frame twice), are the
    # scene's rules: the importer validates the scene, naming agent and frame.
    times = frames / fps
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    offsets = np.append(starts, len(ids)).astype(np.int64)
    walkable, obstacles, notes = _geometry(con, label)
    n = len(starts)
    scene = Scene(names=[str(i) for i in ids[starts].tolist()], ids=ids[starts],
                  fps=np.full(n, fps), offsets=offsets, points=points, times=times,
                  obstacles=obstacles)
    scene.metadata = {"fps": fps, "walkable": walkable}
    return scene, notes


def _geometry(con: sqlite3.Connection, label: str) -> tuple[str | None, Obstacles, list[str]]:
    """The walkable area's WKT, its holes and outline walls as obstacles, and notes."""
    try:
        rows = con.execute("select wkt from geometry").fetchall()
    except sqlite3.Error:
        return None, Obstacles.from_polygons([]), ["no geometry table: no obstacles"]
    if not rows:
        return None, Obstacles.from_polygons([]), ["no geometry: no obstacles"]
    notes = [] if len(rows) == 1 else [f"{len(rows)} geometries: the first is used"]
    try:
        area = polygon_from_wkt(rows[0][0], f"{label}: the geometry")
        polygons = walkable_obstacles(area, f"{label} walkable area")
    except InputError as exc:
        raise JuPedSimError(str(exc)) from None
    holes = int(shapely.get_num_interior_rings(shapely.get_parts(area)).sum())
    notes.append(f"{holes} obstacles and the walkable outline as walls")
    return area.wkt, Obstacles.from_polygons(polygons), notes
