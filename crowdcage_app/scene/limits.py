"""The ranges every input must lie in, checked before anything is allocated or solved.

A hostile or broken input (a file declaring 10^11 points, a manifest of 100,000 nested
brackets, a coordinate of 1e300, ``max_vertices`` of 100,000) gets one line that names
the input and its allowed range, instead of a traceback or a process that eats the
machine.  The README's "Input ranges" lists these.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from .model import SceneError

#: |x|, |y| of path points, obstacles, lassos and handles, metres.
COORDINATE_LIMIT = 1e6
#: |t| of frame times, seconds (about 116 days).
TIME_LIMIT = 1e7
#: Brackets a JSON document (manifest, edit script, report) may nest.
JSON_DEPTH = 64
#: Boundary vertices of a cage.
MAX_VERTICES = (3, 400)
#: Cage margin, in the cage's (scaled) units: metres, or seconds and rows.
MARGIN = (0.0, 100.0)
#: Collision radius, metres (a radius of 1000 m made every pair collide: 11.5 GB).
COLLISION_RADIUS = (0.0, 10.0)
#: Iterations of collision avoidance.
MAX_ITERATIONS = (1, 1000)


class InputError(SceneError):
    """An input lies outside its allowed range; nothing was changed."""


def json_loads(raw: bytes | str, what: str) -> Any:
    """``json.loads`` with the nesting limited to :data:`JSON_DEPTH`.

    Raises
    ------
    InputError
        ``raw`` nests deeper (checked before parsing, so the parser never recurses
        that far).
    json.JSONDecodeError, UnicodeDecodeError
        As ``json.loads``.
    """
    text = raw.decode("utf-8") if isinstance(raw, (bytes, bytearray)) else raw
    depth = _nesting(text)
    if depth > JSON_DEPTH:
        raise InputError(f"{what}: JSON nested {depth} deep; at most {JSON_DEPTH} levels allowed")
    return json.loads(text)


def _nesting(text: str) -> int:
    """The deepest bracket nesting of a JSON text, outside strings (stops counting
    past :data:`JSON_DEPTH`)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > JSON_DEPTH:
                    return deepest
        elif ch in "]}":
            depth -= 1
    return deepest


def check_coordinates(name: str, values: np.ndarray, limit: float = COORDINATE_LIMIT,
                      unit: str = "m") -> None:
    """Every value finite with ``|value| <= limit``; one line naming the first that is not."""
    values = np.asarray(values, dtype=np.float64)
    bad = ~(np.abs(values) <= limit)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"{name}: value {float(values[where]):g} at {list(where)} is outside "
                         f"+-{limit:g} {unit}")


def check_npy_header(fh, stored_bytes: int, what: str) -> tuple[tuple[int, ...], np.dtype]:
    """Read a ``.npy`` header and check the size it declares against ``stored_bytes``.

    Parameters
    ----------
    fh : file
        Positioned at the start of the ``.npy`` data; left after the header.
    stored_bytes : int
        The member's real (uncompressed) size.
    what : str
        Names the array in the message.

    Returns
    -------
    shape, dtype

    Raises
    ------
    InputError
        A bad header, an object dtype, or more data declared than the file holds.
    """
    readers = {(1, 0): np.lib.format.read_array_header_1_0,
               (2, 0): np.lib.format.read_array_header_2_0}
    try:
        version = np.lib.format.read_magic(fh)
        if version not in readers:
            raise ValueError(f"array format version {version} is not one of 1.0, 2.0")
        shape, _, dtype = readers[version](fh)
    except (ValueError, OSError, EOFError, SyntaxError) as exc:
        raise InputError(f"{what}: not a valid array header ({exc})") from None
    if dtype.hasobject:
        raise InputError(f"{what}: holds Python objects, which scene files may not")
    declared = math.prod(shape) * dtype.itemsize
    if declared > stored_bytes:
        raise InputError(f"{what}: declares {math.prod(shape):,} values ({declared:,} bytes) "
                         f"but the file holds {stored_bytes:,} bytes")
    return shape, dtype
