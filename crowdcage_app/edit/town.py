"""The Small Town sample: an edit script that assembles the other samples into a town.

The paper's "Small Town" places 900 characters in a new environment by translating,
rotating, deforming, stitching, copying and pasting group clips.  ``resources/town.json``
does that with the sample scenes: it builds eight buildings around a plaza, inserts
the march, crossing, hopping and zara clips, places copies of them in the streets and
the plaza, stitches two legs of the march into one, bends two marches with cage drags
and ends with collision avoidance.  :func:`town` plays it, op by op, on an empty scene
through an :class:`EditSession` with :func:`~.script.run_script`, as ``crowdcage edit``
does (without its quality figures after every op, which would take longer than the ops).

This module is in ``edit/`` because it drives the edit layer; ``scene/samples.py``
calls it only from its command line, so the scene layer imports nothing above it.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..scene.model import Scene
from ..scene.samples import ZARA_CREDIT
from ..scene.validate import validate
from .registry import operations
from .script import ScriptError, load_script, run_script
from .params import EditParams
from .session import EditSession

#: The script, relative to the working folder (the repository root), as the other
#: defaults of ``python -m crowdcage_app.scene.samples`` are.
TOWN_SCRIPT = Path("resources/town.json")

DESCRIPTION = ("Small Town: {n} characters from the march, crossing, hopping and zara samples "
               "placed in the streets and the plaza of a town of {o} buildings by an edit script "
               "(insert, duplicate, copy and paste, transform, retime, stitch, two cage drags), "
               "then collision avoidance.")


def empty_scene() -> Scene:
    """A scene with no characters, no obstacles and no cages: where the script starts."""
    return Scene(names=[], ids=np.zeros(0, dtype=np.int64), fps=np.zeros(0),
                 offsets=np.zeros(1, dtype=np.int64), points=np.zeros((0, 2)),
                 times=np.zeros(0))


def resolved(ops: list[dict[str, Any]], folder: Path) -> list[dict[str, Any]]:
    """``ops`` with every relative file path (the fields of kind ``path``: ``insert``'s
    and ``import_obstacles``' ``file``) read relative to ``folder``, the script's own.

    The ops themselves read a path relative to the working folder, as ``crowdcage edit``
    does; the sample script names its inputs from where it lies, so that it runs from
    any working folder.
    """
    specs = operations()
    out = []
    for op in ops:
        op = dict(op)
        for f in specs[op["op"]].fields:
            value = op.get(f.name)
            if f.kind == "path" and isinstance(value, str) and not Path(value).is_absolute():
                op[f.name] = str(folder / value)
        out.append(op)
    return out


def script_sha256(script: str | Path) -> str:
    """The SHA-256 of the script's JSON (parsed, keys sorted: line endings and spacing
    do not count), kept in the scene's metadata; the test of the shipped file compares
    it with the script's, so that a changed script whose town was not made again fails."""
    data = json.loads(Path(script).read_bytes())
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def town(script: str | Path = TOWN_SCRIPT) -> Scene:
    """The Small Town: ``script`` played on an empty scene.

    Raises
    ------
    ScriptError
        The script cannot be read, or one of its ops failed (naming its index).
    """
    script = Path(script)
    ops = resolved(load_script(script), script.parent)
    # No op of the script is undone: one step of history is all it needs.
    session = EditSession(empty_scene(), EditParams(history_steps=1, history_mb=0.0))
    try:
        run_script(session, ops, figures=False)
    except ScriptError as exc:
        raise ScriptError(f"{script}: {exc}") from None
    scene = session.scene
    scene.metadata = {"sample": "town", "seed": None,
                      "description": DESCRIPTION.format(n=scene.n_characters,
                                                        o=len(scene.obstacles)),
                      "script": script.name, "script_sha256": script_sha256(script),
                      "credit": ZARA_CREDIT}
    return validate(scene)
