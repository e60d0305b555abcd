"""Edit scripts: a JSON list of operations applied through :class:`EditSession`.

``{"ops": [{"op": "lasso", "id": "c1", "polygon": [[0, 0], [10, 0], [10, 5]]}, ...]}``;
the operations and their fields are those of the registry
(:data:`crowdcage_app.edit.registry.OPS`), listed in the README.  Fields an op does not
know are ignored, so scripts may carry notes.  The first failing operation stops
the run with a :class:`ScriptError` naming its index; the caller then writes nothing.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..scene.limits import InputError, json_loads
from ..scene.model import SceneError
from ..scene.validate import validate
from . import quality
from .registry import operations
from .session import EditSession


class ScriptError(SceneError):
    """An edit script is malformed or one of its operations failed."""


def load_script(path: str | Path) -> list[dict[str, Any]]:
    """Read a script file and check its shape (not yet its cage ids)."""
    try:
        data = json_loads(Path(path).read_bytes(), f"script {path}")
    except InputError as exc:
        raise ScriptError(str(exc)) from None
    except OSError as exc:
        raise ScriptError(f"cannot read script {path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ScriptError(f"script {path} is not valid JSON ({exc})") from None
    return check_script(data)


def check_script(data: Any) -> list[dict[str, Any]]:
    """The list of operations of a parsed script; :class:`ScriptError` if malformed."""
    if not isinstance(data, dict) or not isinstance(data.get("ops"), list):
        raise ScriptError('a script is a JSON object with a list "ops"')
    for k, op in enumerate(data["ops"]):
        if not isinstance(op, dict) or not isinstance(op.get("op"), str):
            raise ScriptError(f'op {k}: expected an object with a string field "op"')
        ops = operations()
        if op["op"] not in ops:
            raise ScriptError(f"op {k}: unknown op {op['op']!r} (known: {', '.join(ops)})")
        missing = [f for f in ops[op["op"]].required if f not in op]
        if missing:
            raise ScriptError(f"op {k} ({op['op']}): missing field {missing[0]!r}")
    return data["ops"]


def quality_figures(session: EditSession) -> dict[str, Any]:
    """The per-op figures of a report: ranges, residuals, distances, monotonicity."""
    scene = session.scene
    figures: dict[str, Any] = {"time_monotonic": quality.time_monotonic(scene),
                               "min_distance_m": quality.min_distance(scene, step=0.5)}
    figures.update(quality.interaction_residuals(scene))
    for space, key in (("spatial", "edge_ratio_range"), ("temporal", "interval_ratio_range")):
        ratios = [quality.edge_ratios(c) for c in scene.cages if c.space == space]
        if ratios:
            both = np.concatenate(ratios)
            figures[key] = [float(both.min()), float(both.max())]
    return figures


def _check_after(session: EditSession, op: dict[str, Any]) -> None:
    """The scene after an op still obeys the model (times increase on every track...),
    so that a failure names the op that caused it, not the save at the end."""
    try:
        validate(session.scene)
    except SceneError as exc:
        hint = ("; a drag op needs its release op, which snaps back into the ranges"
                if op["op"] == "drag" else "")
        raise SceneError(f"leaves the scene invalid: {exc}{hint}") from None


def run_script(session: EditSession, ops: list[dict[str, Any]],
               progress: Callable[[int, int], None] | None = None,
               figures: bool = True) -> list[dict[str, Any]]:
    """Apply ``ops`` in order; return one report entry per op.

    ``figures``: each entry has the :func:`quality_figures` after its op (on a
    thousand characters they take longer than most ops).

    Raises
    ------
    ScriptError
        Naming the index and name of the first op that failed.
    """
    report = []
    for k, op in enumerate(ops):
        start = time.perf_counter()
        try:
            result = operations()[op["op"]].run(session, op)
            _check_after(session, op)
        except SceneError as exc:
            raise ScriptError(f"op {k} ({op['op']}): {exc}") from None
        except (TypeError, ValueError, KeyError, IndexError) as exc:
            # Malformed field values (a string where numbers belong, ragged lists).
            raise ScriptError(f"op {k} ({op['op']}): bad field value ({exc})") from None
        entry = {"index": k, "op": op["op"], "wall_ms": (time.perf_counter() - start) * 1e3}
        if result is not None:
            entry["result"] = result if not isinstance(result, dict) else dict(result)
        if figures:
            entry["quality"] = quality_figures(session)
        report.append(entry)
        if progress is not None:
            progress(k + 1, len(ops))
    return report
