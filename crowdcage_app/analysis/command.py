"""``crowdcage analyze SCENE... [--area] [--line] [--json] [--plots]``: measure with PedPy.

One scene prints a table of its figures; several (an edit's before and after) put
them side by side, measured in the same area and across the same line, which default
to those of the first scene (:mod:`.geometry`).  ``--json`` writes, for one scene,
one object with the per-frame arrays of :meth:`.measure.Measurement.to_json` plus
``"scene"`` (its path); for several, ``{"scenes": [that object per scene, ...]}``.
``--plots DIR`` writes the PNGs of :mod:`.plots`, overlaying the scenes.

Everything is measured and drawn before anything is written, so bad input or a
failing analysis leaves no output; the JSON is written atomically.  This module
imports PedPy and matplotlib only when the command runs: building the command line
parser for another command must stay fast.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from ..scene.model import SceneError

#: Longest piece of a bad ``--area``/``--line`` value quoted in a message.
QUOTE = 60


def add_analyze_parser(sub) -> None:
    """Add the ``analyze`` command to the sub-command parsers ``sub``."""
    p = sub.add_parser(
        "analyze", help="measure density, speed and flow of scenes with PedPy",
        description="Measure classic and Voronoi density and mean speed in an area, and "
                    "N-t and flow across a line, per frame, with PedPy.  Several scenes "
                    "(e.g. before and after an edit) are compared side by side.")
    p.add_argument("scenes", nargs="+", type=Path, metavar="SCENE", help=".crowd scene(s)")
    p.add_argument("--area", metavar="POLYGON",
                   help="convex measurement area as JSON, e.g. '[[24,1],[28,1],[28,7],[24,7]]' "
                        "(default: the box over the middle half of the first scene's path "
                        "points in x and y)")
    p.add_argument("--line", metavar="POLYLINE",
                   help="measurement line as JSON, 2 points, e.g. '[[26,0],[26,8]]' (default: "
                        "the area's chord through its centre across the main walking "
                        "direction)")
    p.add_argument("--json", type=Path, metavar="OUT.json",
                   help="write the measurements per frame as JSON")
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="write density, speed, N-t and fundamental diagram PNGs into this "
                        "folder (made if missing)")
    p.add_argument("--voronoi", action=argparse.BooleanOptionalAction, default=True,
                   help="compute the Voronoi density, the slow part (default: yes)")
    p.add_argument("--voronoi-step", type=int, default=None, metavar="N",
                   help="Voronoi cells on every N-th frame, N >= 1 (default: every frame up "
                        "to 250,000 samples, fewer frames beyond)")


def run_analyze(args: argparse.Namespace) -> int:
    """Measure the scenes, write what was asked for; returns the exit status."""
    from ..scene.fileformat import load_scene
    from .measure import measure_scene

    _check_arguments(args)
    area = None if args.area is None else parse_points(args.area, "--area")
    line = None if args.line is None else parse_points(args.line, "--line")
    scenes = [load_scene(path) for path in args.scenes]
    area, line = _checked(scenes, args.scenes, area, line)
    measured = [measure_scene(scene, area, line, voronoi=args.voronoi,
                              voronoi_step=args.voronoi_step) for scene in scenes]
    labels = _labels(args.scenes)
    _write(args, labels, measured)
    for label, m in zip(labels, measured):
        for note in m.notes:
            print(f"note: {label}: {note}", file=sys.stderr)
    print(summary_text(labels, measured))
    return 0


def parse_points(text: str, option: str) -> np.ndarray:
    """``[[x, y], ...]`` JSON as an ``(m, 2)`` float64 array (the checks are later's).

    Raises
    ------
    SceneError
        Not JSON, or not a list of pairs of numbers.
    """
    quoted = text if len(text) <= QUOTE else text[:QUOTE] + "..."
    try:
        value = json.loads(text)
    except ValueError:
        value = None
    if not (isinstance(value, list) and value and all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
            for p in value)):
        raise SceneError(f"{option}: expected JSON points like [[x, y], [x, y], ...] in "
                         f"metres, got {quoted!r}")
    return np.array(value, dtype=np.float64)


def _check_arguments(args: argparse.Namespace) -> None:
    """Outputs that can be written, inputs that exist, a step in range: else raise."""
    if args.voronoi_step is not None and args.voronoi_step < 1:
        raise SceneError(f"--voronoi-step must be a whole number of frames >= 1, "
                         f"got {args.voronoi_step}")
    for path in args.scenes:
        if not path.is_file():
            raise SceneError(f"cannot read {path}: no such file")
    if args.json is not None:
        if args.json.is_dir():
            raise SceneError(f"--json {args.json} is a folder, expected a file name")
        if str(args.json.parent) and not args.json.parent.is_dir():
            raise SceneError(f"cannot write {args.json}: folder {args.json.parent} does "
                             f"not exist")
        if any(args.json.exists() and os.path.samefile(args.json, p) for p in args.scenes):
            raise SceneError(f"--json {args.json} is an input scene; choose another name")
    if args.plots is not None and args.plots.exists() and not args.plots.is_dir():
        raise SceneError(f"--plots {args.plots} is a file, expected a folder (made if missing)")


def _checked(scenes: list, paths: list[Path], area: np.ndarray | None,
             line: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Area and line, the first scene's defaults for those not given, checked on all."""
    from .geometry import check_area, check_line, default_area, default_line

    for scene, path in zip(scenes, paths):
        where = "" if len(scenes) == 1 else f" ({path})"
        if area is None:
            area = default_area(scene)
        polygon = check_area(area, scene.extent(), f"--area{where}")
        if line is None:
            line = default_line(scene, np.asarray(polygon.exterior.coords)[:-1])
        check_line(line, scene.extent(), f"--line{where}")
    return area, line


def _labels(paths: list[Path]) -> list[str]:
    """File names, or the paths when two scenes share a name."""
    names = [p.name for p in paths]
    return names if len(set(names)) == len(names) else [str(p) for p in paths]


def _write(args: argparse.Namespace, labels: list[str], measured: list) -> None:
    """The JSON and the plots, everything rendered before the first file is written."""
    from ..scene.atomic import atomic_write

    pngs = {}
    if args.plots is not None:
        from .plots import render_plots

        pngs = render_plots(list(zip(labels, measured)))
    if args.json is not None:
        entries = [{"scene": str(path), **m.to_json()} for path, m in zip(args.scenes, measured)]
        document = entries[0] if len(entries) == 1 else {"scenes": entries}
        text = json.dumps(document, allow_nan=False).encode("utf-8")
        atomic_write(args.json, lambda fh: fh.write(text))
    if pngs:
        args.plots.mkdir(parents=True, exist_ok=True)
    for name, data in pngs.items():
        atomic_write(args.plots / name, lambda fh, data=data: fh.write(data))


def summary_text(labels: list[str], measured: list) -> str:
    """The table ``crowdcage analyze`` prints: one column per scene."""
    m0 = measured[0]
    area_m2 = _polygon_area(m0.area)
    # Adding 0.0 turns the -0.0 that rounding leaves into 0.0.
    head = (f"area {(np.round(m0.area, 2) + 0.0).tolist()} ({area_m2:.2f} m^2), "
            f"line {(np.round(m0.line, 2) + 0.0).tolist()} "
            f"({float(np.hypot(*(m0.line[1] - m0.line[0]))):.2f} m)")
    stats = [m.summary() for m in measured]
    rows = [("characters", [str(m.characters) for m in measured]),
            ("frames (fps)", [f"{len(m.frames)} ({m.fps:g})" for m in measured]),
            ("classic density mean / max [1/m^2]",
             [_pair(s["classic_density_mean"], s["classic_density_max"]) for s in stats]),
            ("Voronoi density mean / max [1/m^2]",
             [_pair(s["voronoi_density_mean"], s["voronoi_density_max"]) for s in stats]),
            ("mean speed in the area [m/s]", [_num(s["mean_speed"]) for s in stats]),
            ("crossings of the line", [str(s["crossings"]) for s in stats]),
            ("flow mean / max [1/s]", [_pair(s["flow_mean"], s["flow_max"]) for s in stats])]
    width = max(len(name) for name, _ in rows)
    columns = [max(len(label), *(len(values[k]) for _, values in rows))
               for k, label in enumerate(labels)]
    lines = [head, " " * width + "".join(f"  {lab:>{w}}" for lab, w in zip(labels, columns))]
    lines += [f"{name:<{width}}" + "".join(f"  {v:>{w}}" for v, w in zip(values, columns))
              for name, values in rows]
    return "\n".join(lines)


def _polygon_area(corners: np.ndarray) -> float:
    x, y = corners[:, 0], corners[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


def _num(value: float) -> str:
    return "-" if value != value else f"{value:.3f}"  # NaN: nothing measured


def _pair(mean: float, top: float) -> str:
    return f"{_num(mean)} / {_num(top)}"
