"""CSV export of a scene's paths: one row per path point, ``character,frame,time,x,y``.

``character`` is the character's id, or its name (a *label*) when the names say more
than the ids (:func:`labels`); ``frame`` is the index of the point within the
character, ``time`` its reference time in seconds and ``x, y`` its position in metres.
Floats are written with ``repr`` (the shortest text that reads back as the same
double), so :func:`~crowdcage_app.scene.importers.import_trajectories` of the file
gives bit-identical ids (or the same labels as names), points and times.
Interactions, obstacles, clips and cages are not part of the CSV: save a ``.crowd``
scene file to keep them.

Writing is atomic: the text goes to a temporary file in the target's folder, is
flushed and fsynced, then renamed over the target, so a failure at any point leaves
an existing file as it was and no temporary file behind.
"""

from __future__ import annotations

import os

import numpy as np

from .atomic import atomic_write
from .model import Scene
from .validate import validate

CSV_COLUMNS = ("character", "frame", "time", "x", "y")
HEADER = ",".join(CSV_COLUMNS)
#: Longest character label (characters), read and written.
MAX_LABEL = 200


def labels(scene: Scene) -> list[str] | None:
    """The names, when the ``character`` column keeps them instead of the ids.

    That is when some name is not its character's id, the names are distinct, each is
    a plain field (1..200 characters, no comma, quote or line break, no surrounding
    blanks) and some name is not a number (a column of numbers reads back as ids).
    Otherwise None: the column keeps the ids, and the names are not written.
    """
    names = list(scene.names)
    if all(name == str(i) for name, i in zip(names, scene.ids.tolist())):
        return None
    if len(set(names)) != len(names) or not all(map(_plain, names)):
        return None
    return names if not all(map(_number, names)) else None


def _plain(name: str) -> bool:
    return (0 < len(name) <= MAX_LABEL and name == name.strip()
            and not any(c in name for c in ',"\r\n'))


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def format_csv(scene: Scene) -> str:
    """The CSV text of ``scene``'s paths, header first, ``\\n`` line ends.

    Parameters
    ----------
    scene : Scene
        Validated first, so a broken scene raises before anything is formatted.

    Returns
    -------
    str
        ``P + 1`` lines for ``P`` path points, each ending in ``\\n``.
    """
    validate(scene)
    sizes = np.diff(scene.offsets)
    names = labels(scene)
    character = np.repeat(scene.ids if names is None else np.array(names, dtype=object), sizes)
    frame = np.arange(scene.n_points) - np.repeat(scene.offsets[:-1], sizes)
    # tolist() yields Python ints and floats, whose repr is exact and shortest.
    rows = map("{},{},{!r},{!r},{!r}\n".format, character.tolist(), frame.tolist(),
               scene.times.tolist(), scene.points[:, 0].tolist(), scene.points[:, 1].tolist())
    return HEADER + "\n" + "".join(rows)


def export_csv(scene: Scene, path: str | os.PathLike) -> None:
    """Write ``scene``'s paths to ``path`` as CSV, atomically.

    Raises
    ------
    SceneError
        The scene is invalid (nothing is written), or the file cannot be written
        (``path`` is a folder, its folder is missing or read-only, the disk is full);
        a file already at ``path`` is then unchanged.
    """
    text = format_csv(scene).encode("utf-8")
    atomic_write(path, lambda fh: fh.write(text))
