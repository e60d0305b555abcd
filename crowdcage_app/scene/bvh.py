"""Biovision BVH motion files: read, write, and convert to and from a scene :class:`Clip`.

A BVH file is a joint tree (``HIERARCHY``: ``ROOT`` / ``JOINT`` blocks with an
``OFFSET``, a ``CHANNELS`` list and ``End Site`` leaves) followed by ``MOTION``: a
frame count, a frame time and one row of channel values per frame.  Conventions:

* Joints are kept in file order (depth first), so a parent always precedes its
  children and a joint's channels are the next columns of every frame row.
* Channels may be any of ``X/Y/Zposition`` and ``X/Y/Zrotation``, in any order and
  any number per joint (3 and 6 are the usual ones).  Rotations are in degrees and
  compose in the order listed (intrinsic): ``Zrotation Xrotation Yrotation`` means
  ``R = Rz Rx Ry``.  A position channel *replaces* that coordinate of the joint's
  offset (the convention of the CMU and Bandai Namco files, where the root's or the
  hips' offset is the rest height and the channels the actual position).
* Units are not written in BVH.  ``units="auto"`` picks metres, centimetres,
  millimetres, inches or CMU units (1/0.45 inch) from the size of the skeleton: the
  longest bone chain between two leaves is about 2 m for a person, whatever the
  rest pose (Bandai Namco's bones lie along x in the rest pose, CMU's stand up).
  The values stay in file units; ``unit_scale`` says how many metres one unit is.
* Any line ending (LF, CRLF, CR, mixed) and tab or space separators are accepted.

Every malformed file is refused with a :class:`BvhError` (a :class:`SceneError`)
whose one-line message names the file and, where there is one, the line: a wrong
channel count, an unknown channel, a missing ``MOTION`` section, a frame row with the
wrong number of values, a NaN or infinite value, a file truncated in the hierarchy or
in the frames.

Writing (:func:`write_bvh`) is atomic and prints numbers with 10 significant digits,
so a file read and written again reads back within 1e-6 of the original values.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .model import Clip, SceneError

# Metres per file unit for the units that motion-capture files are written in.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "cmu": 0.0254 / 0.45}
# Longest leaf-to-leaf bone chain of a person, metres: hand to toe is 2.0-2.2 m in the
# CMU and Bandai Namco skeletons; units differ by factors of 2.2 or more, so the guess
# is right for any span from 1.4 m to 2.9 m.
_HUMAN_SPAN = 2.0
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_NUMBER_FORMAT = "%.10g"


class BvhError(SceneError):
    """A BVH file or clip cannot be read or written; the message names the file and line."""


@dataclass(eq=False)
class Bvh:
    """The content of one BVH file.

    Attributes
    ----------
    names : list of str, length J
        Joint names in file order.
    parents : (J,) int64
        Parent joint of each joint, -1 for the root; ``parents[j] < j``.
    offsets : (J, 3) float64
        ``OFFSET`` of each joint from its parent, file units.
    channels : list of list of str, length J
        ``CHANNELS`` of each joint in file order.
    end_parents : (E,) int64
        Joint that each ``End Site`` hangs from.
    end_offsets : (E, 3) float64
        ``OFFSET`` of each end site, file units.
    frame_time : float
        Seconds per frame.
    motion : (F, C) float64
        Channel values per frame, ``C = sum(len(ch) for ch in channels)``; positions in
        file units, rotations in degrees.
    units : str
        Name of the file unit: a key of :data:`UNITS`, or ``"custom"``.
    unit_scale : float
        Metres per file unit.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[list[str]]
    end_parents: np.ndarray
    end_offsets: np.ndarray
    frame_time: float
    motion: np.ndarray
    units: str = "m"
    unit_scale: float = 1.0
    columns: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.columns = np.concatenate([[0], np.cumsum([len(c) for c in self.channels])]).astype(np.int64)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_frames(self) -> int:
        return len(self.motion)

    def joint_columns(self, j: int) -> slice:
        """Columns of ``motion`` that hold joint ``j``'s channels."""
        return slice(int(self.columns[j]), int(self.columns[j + 1]))

    def to_clip(self, name: str, source: str | None = None) -> Clip:
        """This motion as a scene :class:`Clip` (meta: hierarchy, channels, frame time, units)."""
        meta = {"format": "bvh", "joints": list(self.names), "parents": self.parents.tolist(),
                "channels": [list(c) for c in self.channels],
                "end_parents": self.end_parents.tolist(), "frame_time": float(self.frame_time),
                "units": self.units, "unit_scale": float(self.unit_scale)}
        if source is not None:
            meta["source"] = source
        return Clip(name=name, meta=meta, arrays={
            "offsets": self.offsets.copy(), "end_offsets": self.end_offsets.copy(),
            "motion": self.motion.copy()})

    @classmethod
    def from_clip(cls, clip: Clip) -> "Bvh":
        """The BVH data of a clip made by :meth:`to_clip`.

        Raises
        ------
        BvhError
            The clip is not a BVH clip or its fields disagree (names the clip).
        """
        meta, arrays = clip.meta, clip.arrays
        try:
            bvh = cls(names=list(meta["joints"]), parents=np.asarray(meta["parents"], dtype=np.int64),
                      offsets=np.asarray(arrays["offsets"], dtype=np.float64).reshape(-1, 3),
                      channels=[list(c) for c in meta["channels"]],
                      end_parents=np.asarray(meta["end_parents"], dtype=np.int64).reshape(-1),
                      end_offsets=np.asarray(arrays["end_offsets"], dtype=np.float64).reshape(-1, 3),
                      frame_time=float(meta["frame_time"]),
                      motion=np.asarray(arrays["motion"], dtype=np.float64),
                      units=str(meta["units"]), unit_scale=float(meta["unit_scale"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise BvhError(f"clip {clip.name!r} is not a BVH clip ({type(exc).__name__}: {exc})") from None
        check_bvh(bvh, f"clip {clip.name!r}")
        return bvh


#: Largest |value| of a BVH offset or channel (file units, or degrees).
BVH_VALUE_LIMIT = 1e6

def check_bvh(bvh: Bvh, label: str) -> None:
    """Raise :class:`BvhError` (message starting with ``label``) unless ``bvh`` is consistent."""
    j = bvh.n_joints
    if j == 0:
        raise BvhError(f"{label}: no joints")
    if len(bvh.parents) != j or not _depth_first(bvh.parents):
        raise BvhError(f"{label}: joints must be in depth-first order from the root (joint 0)")
    if bvh.offsets.shape != (j, 3) or len(bvh.channels) != j:
        raise BvhError(f"{label}: {j} joints but offsets {bvh.offsets.shape} and "
                       f"{len(bvh.channels)} channel lists")
    for name, chans in zip(bvh.names, bvh.channels):
        problem = _channel_problem(chans)
        if problem:
            raise BvhError(f"{label}: joint {name!r}: {problem}")
    if len(bvh.end_parents) != len(bvh.end_offsets) or (
            len(bvh.end_parents) and not ((bvh.end_parents >= 0) & (bvh.end_parents < j)).all()):
        raise BvhError(f"{label}: end sites must hang from joints 0..{j - 1}")
    if not (math.isfinite(bvh.frame_time) and bvh.frame_time > 0):
        raise BvhError(f"{label}: frame time must be a positive number, got {bvh.frame_time!r}")
    if bvh.motion.ndim != 2 or bvh.motion.shape[1] != bvh.columns[-1]:
        raise BvhError(f"{label}: motion has shape {bvh.motion.shape}, the channels need "
                       f"{int(bvh.columns[-1])} columns")
    if len(bvh.motion) == 0:
        raise BvhError(f"{label}: no frames")
    check_values(bvh, label)
    if not (math.isfinite(bvh.unit_scale) and bvh.unit_scale > 0):
        raise BvhError(f"{label}: unit scale must be a positive number, got {bvh.unit_scale!r}")


def check_values(bvh: Bvh, label: str) -> None:
    """Offsets and motion finite and within :data:`BVH_VALUE_LIMIT` (one line otherwise)."""
    for what, values in (("offsets", bvh.offsets), ("end offsets", bvh.end_offsets),
                         ("motion", bvh.motion)):
        if not np.isfinite(values).all():
            raise BvhError(f"{label}: non-finite value in {what}")
        # Positions in the file's units and angles in degrees: 1e6 is far beyond any
        # skeleton or turn, and bigger values overflow the forward kinematics.
        if not (np.abs(values) <= BVH_VALUE_LIMIT).all():
            raise BvhError(f"{label}: a value in {what} is outside +-{BVH_VALUE_LIMIT:g}")


def _depth_first(parents: np.ndarray) -> bool:
    """True if joint 0 is the only root and joints are numbered in depth-first order.

    That is the file order, which the frame columns follow: each joint's parent is its
    predecessor or one of the predecessor's ancestors.
    """
    if len(parents) == 0 or parents[0] != -1:
        return False
    path = [0]  # ancestors of the previous joint, itself last
    for j in range(1, len(parents)):
        p = int(parents[j])
        while path and path[-1] != p:
            path.pop()
        if not path:
            return False
        path.append(j)
    return True


def _channel_problem(chans: list[str]) -> str | None:
    unknown = [c for c in chans if c not in POSITION_CHANNELS + ROTATION_CHANNELS]
    if unknown:
        return (f"unknown channel {unknown[0]!r} (expected "
                f"{', '.join(POSITION_CHANNELS + ROTATION_CHANNELS)})")
    if len(set(chans)) != len(chans):
        return "a channel is listed twice"
    return None


def rotation_order(chans: list[str]) -> str:
    """Axes of a joint's rotation channels in file order, e.g. ``"ZXY"`` ("" for none)."""
    return "".join(c[0] for c in chans if c in ROTATION_CHANNELS)


def span(bvh: Bvh) -> float:
    """Longest chain of bones between two leaves (end sites included), file units.

    Rotation-free, so it measures the skeleton whatever its rest pose.
    """
    n = bvh.n_joints
    bone = np.linalg.norm(bvh.offsets, axis=1)
    # Two longest downward chains below each joint; children come after parents, so
    # one backward sweep settles every joint before its parent is visited.
    best = np.zeros((n, 2))
    for e, p in zip(bvh.end_parents.tolist(), np.linalg.norm(bvh.end_offsets, axis=1).tolist()):
        best[e] = np.sort([best[e, 0], best[e, 1], p])[::-1][:2]
    for child in range(n - 1, 0, -1):
        p = bvh.parents[child]
        best[p] = np.sort([best[p, 0], best[p, 1], best[child, 0] + bone[child]])[::-1][:2]
    return float(best.sum(axis=1).max())


def guess_units(bvh: Bvh) -> str:
    """The key of :data:`UNITS` that makes :func:`span` closest to a person's (log scale)."""
    size = span(bvh)
    if size <= 0:
        return "m"
    return min(UNITS, key=lambda u: abs(math.log(size * UNITS[u] / _HUMAN_SPAN)))


# -- reading --------------------------------------------------------------------------
@dataclass
class _Block:
    """A ``ROOT``/``JOINT`` or ``End Site`` being parsed."""

    kind: str  # "joint" or "end"
    index: int
    line: int
    has_offset: bool = False
    has_channels: bool = False


def read_bvh(path: str | os.PathLike, units: str | float = "auto") -> Bvh:
    """Read a BVH file.

    Parameters
    ----------
    path : path-like
    units : str or float
        ``"auto"`` (see module docstring), a key of :data:`UNITS`, or metres per unit.

    Returns
    -------
    Bvh

    Raises
    ------
    BvhError
        Unreadable or malformed file; the one-line message names the file and line.
    """
    label = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise BvhError(f"cannot read {label}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise BvhError(f"{label} is not a text file (invalid UTF-8 at byte {exc.start})") from None
    bvh = parse_bvh(text, label)
    check_values(bvh, label)         # before the unit guess measures the skeleton
    if units == "auto":
        bvh.units = guess_units(bvh)
        bvh.unit_scale = UNITS[bvh.units]
    elif isinstance(units, str):
        if units not in UNITS:
            raise BvhError(f"unknown units {units!r}: choose auto, {', '.join(UNITS)} or a number")
        bvh.units, bvh.unit_scale = units, UNITS[units]
    else:
        if not (math.isfinite(units) and units > 0):
            raise BvhError(f"units must be a positive number of metres, got {units!r}")
        bvh.units, bvh.unit_scale = "custom", float(units)
    return bvh


def parse_bvh(text: str, label: str = "<bvh>") -> Bvh:
    """Parse BVH text (``label`` names it in messages); units are left as metres."""
    lines = text.splitlines()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    end_parents: list[int] = []
    end_offsets: list[list[float]] = []
    stack: list[_Block] = []
    pending: _Block | None = None
    k = _next_line(lines, 0)
    if k is None:
        raise BvhError(f"{label} is empty")
    if lines[k].split() != ["HIERARCHY"]:
        raise BvhError(f"{label} line {k + 1}: expected 'HIERARCHY', found {_show(lines[k])}")
    root_done = False
    while True:
        k = _next_line(lines, k + 1)
        if k is None:
            where = f"joint {names[stack[-1].index]!r}" if stack else "the hierarchy"
            raise BvhError(f"{label} line {len(lines)}: file ends inside {where}; "
                           f"no MOTION section")
        tokens, at = lines[k].split(), f"{label} line {k + 1}"
        key = tokens[0]
        if key == "MOTION":
            if pending is not None or stack or not root_done:
                raise BvhError(f"{at}: MOTION before the hierarchy is closed")
            break
        if pending is not None and key != "{":
            raise BvhError(f"{at}: expected '{{' to open the block of line {pending.line}, "
                           f"found {_show(lines[k])}")
        if key in ("ROOT", "JOINT"):
            if root_done:
                raise BvhError(f"{at}: {key} after the root joint is closed (one ROOT per file)")
            if (key == "ROOT") != (not stack):
                raise BvhError(f"{at}: {key} out of place")
            if stack and stack[-1].kind == "end":
                raise BvhError(f"{at}: an End Site cannot have joints")
            if len(tokens) < 2 or tokens[-1] == "{" and len(tokens) < 3:
                raise BvhError(f"{at}: {key} without a name")
            opens = tokens[-1] == "{"
            name = " ".join(tokens[1:-1] if opens else tokens[1:])
            if name in names:
                raise BvhError(f"{at}: joint name {name!r} is used twice")
            names.append(name)
            parents.append(stack[-1].index if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            pending = _Block("joint", len(names) - 1, k + 1)
            if opens:
                stack.append(pending)
                pending = None
        elif key == "End":
            if not stack or stack[-1].kind == "end" or tokens[1:2] != ["Site"]:
                raise BvhError(f"{at}: {_show(lines[k])} out of place")
            end_parents.append(stack[-1].index)
            end_offsets.append([0.0, 0.0, 0.0])
            pending = _Block("end", len(end_parents) - 1, k + 1)
            if tokens[-1] == "{":
                stack.append(pending)
                pending = None
        elif key == "{":
            if pending is None or len(tokens) != 1:
                raise BvhError(f"{at}: unexpected '{{'")
            stack.append(pending)
            pending = None
        elif key == "OFFSET":
            if not stack or stack[-1].has_offset:
                raise BvhError(f"{at}: OFFSET out of place")
            values = _numbers(tokens[1:], at, "OFFSET")
            if len(values) != 3:
                raise BvhError(f"{at}: OFFSET needs 3 numbers, found {len(values)}")
            block = stack[-1]
            (offsets if block.kind == "joint" else end_offsets)[block.index] = values
            block.has_offset = True
        elif key == "CHANNELS":
            if not stack or stack[-1].kind != "joint" or stack[-1].has_channels:
                raise BvhError(f"{at}: CHANNELS out of place")
            try:
                count = int(tokens[1])
            except (IndexError, ValueError):
                raise BvhError(f"{at}: CHANNELS needs a count, found {_show(lines[k])}") from None
            listed = tokens[2:]
            if count != len(listed):
                raise BvhError(f"{at}: CHANNELS says {count} but lists {len(listed)}")
            problem = _channel_problem(listed)
            if problem:
                raise BvhError(f"{at}: {problem}")
            channels[stack[-1].index] = listed
            stack[-1].has_channels = True
        elif key == "}":
            if not stack or len(tokens) != 1:
                raise BvhError(f"{at}: unexpected '}}'")
            block = stack.pop()
            if not block.has_offset:
                raise BvhError(f"{label} line {block.line}: block has no OFFSET")
            if block.kind == "joint" and not block.has_channels:
                raise BvhError(f"{label} line {block.line}: joint {names[block.index]!r} has no CHANNELS")
            root_done = not stack
        else:
            raise BvhError(f"{at}: unexpected {_show(lines[k])} in the hierarchy")
    frames, frame_time, first_row = _motion_header(lines, k, label)
    bvh = Bvh(names=names, parents=np.array(parents, dtype=np.int64),
              offsets=np.array(offsets, dtype=np.float64).reshape(-1, 3), channels=channels,
              end_parents=np.array(end_parents, dtype=np.int64),
              end_offsets=np.array(end_offsets, dtype=np.float64).reshape(-1, 3),
              frame_time=frame_time, motion=np.zeros((0, 0)))
    bvh.motion = _frame_rows(lines, first_row, frames, int(bvh.columns[-1]), label)
    return bvh


def _next_line(lines: list[str], start: int) -> int | None:
    """Index of the first non-blank line at or after ``start``, or None."""
    for k in range(start, len(lines)):
        if lines[k].strip():
            return k
    return None


def _show(line: str) -> str:
    text = line.strip()
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _numbers(tokens: list[str], at: str, what: str) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise BvhError(f"{at}: {what} values must be numbers, found {' '.join(tokens)!r}") from None
    if not all(map(math.isfinite, values)):
        raise BvhError(f"{at}: {what} has a non-finite value")
    return values


def _motion_header(lines: list[str], motion_line: int, label: str) -> tuple[int, float, int]:
    """``(frames, frame_time, index of the first frame row)`` after the MOTION line."""
    k = _next_line(lines, motion_line + 1)
    if k is None:
        raise BvhError(f"{label} line {motion_line + 1}: file ends after MOTION (no 'Frames:')")
    tokens = lines[k].split()
    if len(tokens) != 2 or tokens[0] != "Frames:":
        raise BvhError(f"{label} line {k + 1}: expected 'Frames: N', found {_show(lines[k])}")
    try:
        frames = int(tokens[1])
    except ValueError:
        raise BvhError(f"{label} line {k + 1}: frame count {tokens[1]!r} is not an integer") from None
    if frames < 1:
        raise BvhError(f"{label} line {k + 1}: frame count must be at least 1, got {frames}")
    k2 = _next_line(lines, k + 1)
    if k2 is None:
        raise BvhError(f"{label} line {k + 1}: file ends before 'Frame Time:'")
    tokens = lines[k2].split()
    if len(tokens) != 3 or tokens[:2] != ["Frame", "Time:"]:
        raise BvhError(f"{label} line {k2 + 1}: expected 'Frame Time: SECONDS', found {_show(lines[k2])}")
    try:
        frame_time = float(tokens[2])
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BvhError(f"{label} line {k2 + 1}: frame time must be a positive number, got {tokens[2]!r}")
    return frames, frame_time, k2 + 1


def _frame_rows(lines: list[str], first: int, frames: int, columns: int, label: str) -> np.ndarray:
    """The ``(frames, columns)`` values of the frame rows from line index ``first``."""
    index = [k for k in range(first, len(lines)) if lines[k].strip()]
    rows = [lines[k] for k in index]
    counts = np.fromiter((len(r.split()) for r in rows), dtype=np.int64, count=len(rows))
    wrong = np.flatnonzero(counts != columns)
    if len(wrong):
        r = int(wrong[0])
        cut = " (truncated?)" if r == len(rows) - 1 and counts[r] < columns else ""
        raise BvhError(f"{label} line {index[r] + 1}: frame {r + 1} has {int(counts[r])} values, "
                       f"the channels need {columns}{cut}")
    if len(rows) != frames:
        if len(rows) < frames:
            raise BvhError(f"{label} line {len(lines) + 1}: file ends after {len(rows)} of the "
                           f"{frames} frames given by 'Frames:' (truncated)")
        raise BvhError(f"{label} line {index[frames] + 1}: more frame rows than the {frames} "
                       f"given by 'Frames:'")
    try:
        values = np.array(" ".join(rows).split(), dtype=np.float64).reshape(frames, columns)
    except ValueError:
        for k, row in zip(index, rows):
            try:
                np.array(row.split(), dtype=np.float64)
            except ValueError:
                bad = next(t for t in row.split() if not _is_number(t))
                raise BvhError(f"{label} line {k + 1}: {bad!r} is not a number") from None
        raise
    finite = np.isfinite(values)
    if not finite.all():
        r, c = (int(v) for v in np.argwhere(~finite)[0])
        raise BvhError(f"{label} line {index[r] + 1}: non-finite value {rows[r].split()[c]!r} "
                       f"in frame {r + 1}")
    return values


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


# -- writing --------------------------------------------------------------------------
def format_bvh(bvh: Bvh) -> str:
    """BVH text of ``bvh`` (checked first), tab-indented, ``\\n`` line ends."""
    check_bvh(bvh, "BVH data")
    children: list[list[int]] = [[] for _ in range(bvh.n_joints)]
    for j in range(1, bvh.n_joints):
        children[int(bvh.parents[j])].append(j)
    ends: list[list[int]] = [[] for _ in range(bvh.n_joints)]
    for e, p in enumerate(bvh.end_parents.tolist()):
        ends[p].append(e)
    out = ["HIERARCHY"]

    def offset(values: np.ndarray) -> str:
        return "OFFSET " + " ".join(_NUMBER_FORMAT % v for v in values.tolist())

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        out.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {bvh.names[j]}")
        out.append(pad + "{")
        out.append(f"{pad}\t{offset(bvh.offsets[j])}")
        out.append(f"{pad}\tCHANNELS {len(bvh.channels[j])}"
                   + "".join(" " + c for c in bvh.channels[j]))
        for child in children[j]:
            joint(child, depth + 1)
        for e in ends[j]:
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\t{offset(bvh.end_offsets[e])}",
                        f"{pad}\t}}"])
        out.append(pad + "}")

    joint(0, 0)
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {_NUMBER_FORMAT % bvh.frame_time}"]
    row = " ".join([_NUMBER_FORMAT] * bvh.motion.shape[1])
    out.extend(row % tuple(values) for values in bvh.motion.tolist())
    return "\n".join(out) + "\n"


def write_bvh(bvh: Bvh, path: str | os.PathLike) -> None:
    """Write ``bvh`` to ``path`` atomically.

    Raises
    ------
    BvhError
        Inconsistent data (nothing written), or the file cannot be written (a file
        already at ``path`` is then unchanged).
    """
    text = format_bvh(bvh).encode("utf-8")
    atomic_write(path, lambda fh: fh.write(text), BvhError)
