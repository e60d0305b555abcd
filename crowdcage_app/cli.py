"""The ``crowdcage`` command: the editor, plus ``import``, ``info``, ``edit``, ``export``,
``simulate`` and ``analyze``.

``crowdcage [SCENE]`` opens the editor (the bundled ``march`` scene by default); the
sub-commands work headless over the same core.  Bad input ends the command with one
line on stderr naming what is wrong, exit status 1 (2 for a malformed command line),
no traceback, no partial output file, and the input untouched.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Sequence

from . import __version__
from .scene.model import SceneError

COMMANDS = ("import", "info", "edit", "export", "simulate", "analyze")
DEFAULT_SCENE = Path(__file__).resolve().parent.parent / "sample_scenes" / "march.crowd"


class CommandError(Exception):
    """A command cannot run; the message is the one line the user sees."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line in one line instead of usage + error."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse hook
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _import_parser(sub) -> None:
    from .scene.importers import FORMATS

    p = sub.add_parser("import", help="convert trajectory data into a .crowd scene",
                       description="Convert pedestrian trajectories into a .crowd scene.")
    p.add_argument("source", type=Path, help="trajectory file (obsmat, trajnet, hermes, csv), "
                   "a JuPedSim .sqlite run or a USD .usda/.usdc/.usd stage")
    p.add_argument("-o", "--output", type=Path, required=True, help="scene file to write")
    p.add_argument("--format", default="auto", choices=("auto", *FORMATS),
                   help="input format (default: detect from the file)")
    p.add_argument("--dt", type=float, default=None,
                   help="seconds per annotation step (default: 0.4, hermes 1/16)")
    p.add_argument("--groups", type=Path, default=None,
                   help="groups file: ids walking together, one group per line "
                        "(default: groups.txt beside an obsmat file)")
    p.add_argument("--clip", type=Path, default=None, metavar="WALK.bvh",
                   help="BVH locomotion clip given to every character (looped, "
                        "time-warped to each character's speed)")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print import notes")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="crowdcage", description=(
        "CrowdCage command line. Run 'crowdcage [SCENE]' to open the editor."))
    parser.add_argument("--version", action="version", version=f"crowdcage {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _import_parser(sub)
    p = sub.add_parser("info", help="summarise a scene", description="Summarise a .crowd scene.")
    p.add_argument("scene", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p = sub.add_parser("edit", help="apply an edit script to a scene",
                       description="Apply a JSON edit script (see the README) to a scene.")
    p.add_argument("scene", type=Path)
    p.add_argument("script", type=Path)
    p.add_argument("-o", "--output", type=Path, required=True, help="edited scene to write")
    p.add_argument("--report", type=Path, default=None,
                   help="write per-op timings and quality figures as JSON")
    p.add_argument("--history-steps", type=int, default=None, metavar="N",
                   help="undo steps kept (default: $CROWDCAGE_HISTORY_STEPS or 200)")
    p.add_argument("--history-mb", type=float, default=None, metavar="MB",
                   help="memory the undo steps may hold (default: $CROWDCAGE_HISTORY_MB "
                        "or 1024)")
    p = sub.add_parser("export", help="write a scene in another format",
                       description="Export a .crowd scene.")
    p.add_argument("scene", type=Path)
    p.add_argument("--format", required=True, choices=("csv", "bvh", "usd"),
                   help="output format: csv paths, bvh (one file per character into the "
                        "folder OUTPUT) or usd (a .usda/.usdc stage)")
    p.add_argument("-o", "--output", type=Path, required=True)
    from .analysis.command import add_analyze_parser
    from .simulate.command import add_simulate_parser

    add_simulate_parser(sub)
    add_analyze_parser(sub)
    return parser


def _editor_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="crowdcage", description=(
        "Open the CrowdCage editor. Sub-commands: " + ", ".join(COMMANDS)
        + " (crowdcage COMMAND --help)."))
    parser.add_argument("--version", action="version", version=f"crowdcage {__version__}")
    parser.add_argument("scene", nargs="?", type=Path, default=None,
                        help="scene to open (default: the bundled march sample)")
    parser.add_argument("--script", type=Path, default=None, metavar="EDIT.json",
                        help="apply this edit script through the editor's tools first")
    parser.add_argument("--screenshot", type=Path, default=None, metavar="PNG",
                        help="render the window to this PNG and quit")
    return parser


def _check_output(output: Path, *inputs: Path) -> None:
    if output.is_dir():
        raise CommandError(f"output {output} is a folder, expected a file name")
    if not output.parent.is_dir() and str(output.parent):
        raise CommandError(f"cannot write {output}: folder {output.parent} does not exist")
    for source in inputs:
        if source.exists() and output.exists() and os.path.samefile(source, output):
            raise CommandError(f"output {output} is the input file; choose another name")


def _cmd_import(args: argparse.Namespace) -> int:
    from .scene.fileformat import save_scene
    from .scene.importers import import_trajectories

    if args.dt is not None and not (args.dt > 0 and args.dt < float("inf")):
        raise CommandError(f"--dt must be a positive number of seconds, got {args.dt}")
    _check_output(args.output, args.source)
    result = import_trajectories(args.source, format=args.format, dt=args.dt, groups=args.groups)
    if args.clip is not None:
        from .motion.attach import attach_clip, describe_clip, load_clip

        attach_clip(result.scene, load_clip(args.clip))
        result.warnings.append(describe_clip(result.scene.clips[-1]) + ", on every character")
    save_scene(result.scene, args.output)
    if not args.quiet:
        for note in result.warnings:
            print(f"note: {note}", file=sys.stderr)
        s = result.scene
        print(f"wrote {args.output}: {s.n_characters} characters, {s.n_points} points, "
              f"{len(s.spatial)} spatial interactions")
    return 0


def scene_summary(scene) -> dict:
    """The fields ``crowdcage info --json`` prints."""
    return {
        "characters": scene.n_characters,
        "points": scene.n_points,
        "duration": scene.duration(),
        "extent": list(scene.extent()),
        "interactions": len(scene.spatial) + len(scene.temporal),
        "spatial_interactions": len(scene.spatial),
        "temporal_interactions": len(scene.temporal),
        "obstacles": len(scene.obstacles),
        "cages": len(scene.cages),
        "clips": len(scene.clips),
        "fps": sorted({float(f) for f in scene.fps}),
        "metadata": scene.metadata,
    }


def _cmd_info(args: argparse.Namespace) -> int:
    from .scene.fileformat import load_scene

    summary = scene_summary(load_scene(args.scene))
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    x0, y0, x1, y1 = summary["extent"]
    print(f"{args.scene}\n"
          f"  characters   {summary['characters']}\n"
          f"  points       {summary['points']}\n"
          f"  duration     {summary['duration']:.2f} s\n"
          f"  extent       x {x0:.2f} .. {x1:.2f} m, y {y0:.2f} .. {y1:.2f} m\n"
          f"  interactions {summary['spatial_interactions']} spatial, "
          f"{summary['temporal_interactions']} temporal\n"
          f"  obstacles    {summary['obstacles']}\n"
          f"  cages        {summary['cages']}\n"
          f"  clips        {summary['clips']}")
    return 0


def _cmd_edit(args: argparse.Namespace) -> int:
    from .edit.script import load_script, run_script
    from .edit.session import EditSession
    from .scene.atomic import atomic_write
    from .scene.fileformat import load_scene, save_scene

    _check_output(args.output, args.scene, args.script)
    if args.report is not None:
        _check_output(args.report, args.scene, args.script, args.output)
    scene = load_scene(args.scene)
    ops = load_script(args.script)
    session = EditSession(scene)
    session.params.history_steps = _budget(args.history_steps, "CROWDCAGE_HISTORY_STEPS", int,
                                           session.params.history_steps)
    session.params.history_mb = _budget(args.history_mb, "CROWDCAGE_HISTORY_MB", float,
                                        session.params.history_mb)
    session.apply_history_budget()
    report = run_script(session, ops)
    save_scene(scene, args.output)
    if args.report is not None:
        text = json.dumps({"scene": str(args.scene), "script": str(args.script), "ops": report},
                          indent=1).encode("utf-8")
        atomic_write(args.report, lambda fh: fh.write(text))
    print(f"wrote {args.output}: {len(ops)} ops applied, {len(scene.cages)} cages")
    return 0


def _budget(given, variable: str, kind, default):
    """An option's value, else the environment variable's, else ``default``."""
    if given is not None:
        return given
    text = os.environ.get(variable)
    if text is None:
        return default
    try:
        return kind(text)
    except ValueError:
        raise SceneError(f"{variable}: expected {'an integer' if kind is int else 'a number'}, "
                         f"got {text!r}") from None


def _cmd_export(args: argparse.Namespace) -> int:
    from .scene.csv_export import export_csv
    from .scene.fileformat import load_scene

    if args.format != "bvh":  # bvh writes into a folder; export_bvh checks it
        _check_output(args.output, args.scene)
    scene = load_scene(args.scene)
    if args.format == "csv":
        export_csv(scene, args.output)
        print(f"wrote {args.output}: {scene.n_points} rows")
    elif args.format == "bvh":
        from .motion.export import export_bvh

        print(f"wrote {args.output}: {len(export_bvh(scene, args.output))} BVH files")
    else:
        from .motion.export import export_usd

        counts = export_usd(scene, args.output)
        print(f"wrote {args.output}: {counts['skeletons']} skeletons, "
              f"{counts['transforms']} moving transforms")
    return 0


def _open_editor(args: argparse.Namespace) -> int:
    scene = args.scene or DEFAULT_SCENE
    if not scene.exists():
        raise CommandError(f"cannot open {scene}: no such file (commands: {', '.join(COMMANDS)})")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            or os.environ.get("QT_QPA_PLATFORM")):
        raise CommandError("no display to open the editor on: run it in a desktop session, "
                           "under xvfb-run, or use the headless commands "
                           "(crowdcage import/info/edit/export)")
    from .ui.app import run_editor

    if args.script is not None and not args.script.is_file():
        raise CommandError(f"cannot read script {args.script}: no such file")
    if args.screenshot is not None:
        _check_output(args.screenshot, scene)
    return run_editor(scene, screenshot=args.screenshot, script=args.script)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate.command import run_simulate

    _check_output(args.output, args.scenario)
    return run_simulate(args)


def _cmd_analyze(args: argparse.Namespace) -> int:
    from .analysis.command import run_analyze

    return run_analyze(args)


_HANDLERS = {"import": _cmd_import, "info": _cmd_info, "edit": _cmd_edit, "export": _cmd_export,
             "simulate": _cmd_simulate, "analyze": _cmd_analyze}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``crowdcage``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in COMMANDS:
            args = _build_parser().parse_args(argv)
            return _HANDLERS[args.command](args)
        return _open_editor(_editor_parser().parse_args(argv))
    except (CommandError, SceneError) as exc:
        print(f"crowdcage: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("crowdcage: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:  # argparse: --help, --version, or a malformed command line
        return exc.code if isinstance(exc.code, int) else 2


if __name__ == "__main__":
    sys.exit(main())
