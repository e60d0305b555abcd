"""Edit scripts applied through the editor window, along the paths the mouse takes.

Each op of :data:`crowdcage_app.edit.script.OPS` calls what the tool for it calls: the
:class:`~.editor.Editor` method (as a job, with its progress dialog) or, for a drag,
the :class:`~.drag_controller.DragController` (the solver thread, its previews, the
commit on release).  The first failing op stops the run with a :class:`ScriptError`
naming it, as ``crowdcage edit`` does.
"""

from __future__ import annotations

from typing import Any

from ..edit.script import ScriptError, check_script
from ..scene.model import SceneError

# op -> (editor method, {script field: keyword}) for the ops that map one to one.
_EDITOR_OPS: dict[str, tuple[str, dict[str, str]]] = {
    "append": ("append", {"polygon": "polygon", "cage": "cage_id"}),
    "crop": ("crop", {"polygon": "polygon", "cage": "cage_id"}),
    "cut": ("cut", {"line": "line", "cage": "cage_id", "ids": "ids"}),
    "merge": ("merge", {"cages": "cages", "id": "cage_id"}),
    "resolve_overlap": ("resolve_overlap", {"cages": "cages", "radius": "radius", "keep": "keep",
                                            "strategy": "strategy"}),
    "convert": ("convert", {"cage": "cage_id", "id": "new_id"}),
    "set_cage": ("set_cage", {"cage": "cage_id", "boundary_interactions": "mode"}),
    "delete": ("delete", {"cage": "cages"}),
    "undo": ("undo", {}),
    "redo": ("redo", {}),
}


def apply_script(window, data: Any) -> None:
    """Apply a parsed edit script (``{"ops": [...]}``) in ``window``.

    Raises
    ------
    ScriptError
        The script is malformed or an op failed (``"op 3 (cut): ..."``); the ops
        before it stay applied.
    """
    ops = check_script(data)
    errors: list[str] = []

    def collect(title: str, text: str) -> None:
        errors.append(text)

    editor = window.editor
    editor.error.disconnect(window.show_error)   # a script reports, it shows no boxes
    editor.error.connect(collect)
    try:
        for k, op in enumerate(ops):
            try:
                _apply(window, op)
            except SceneError as exc:
                errors.append(str(exc))
            except (TypeError, ValueError, KeyError, IndexError) as exc:
                # Malformed field values (a string where numbers belong, ragged lists).
                errors.append(f"bad field value ({exc})")
            window.jobs.wait()
            if errors:
                raise ScriptError(f"op {k} ({op['op']}): {errors[0]}")
    finally:
        editor.error.disconnect(collect)
        editor.error.connect(window.show_error)


def _space_of(window, op: dict) -> str:
    return window.session.cage(op["cage"]).space if "cage" in op else "spatial"


def _apply(window, op: dict) -> None:
    editor, name = window.editor, op["op"]
    if name == "lasso":
        options = {key: op[field] for field, key in
                   (("id", "cage_id"), ("margin", "margin"), ("max_vertices", "max_vertices"),
                    ("boundary_interactions", "boundary_interactions"))
                   if field in op}
        editor.lasso(op.get("space", "spatial"), op["polygon"], **options)
    elif name == "drag":
        if editor.now("drag", lambda: editor.session.cage(op["cage"])) is not None:
            window.drags.drive(op["cage"], op["handles"], list(op.get("pins", ())),
                               model=op.get("model"))
    elif name == "release":
        if not window.drags.drive_release(op["cage"]):
            editor.now("release", lambda: editor.session.release(op["cage"]))
    elif name == "sort_tracks":
        options = {f: op[f] for f in ("angle", "cage", "order") if f in op}
        editor.sort_tracks(op["key"], **options)
    elif name == "avoid_collisions":
        options = {f: op[f] for f in ("radius", "max_iterations", "obstacles_only", "strategy",
                                      "max_push", "wait_cost") if f in op}
        editor.resolve_collisions(**options)
    else:
        method, fields = _EDITOR_OPS[name]
        kwargs = {key: op[field] for field, key in fields.items() if field in op}
        if name == "delete":
            kwargs["cages"] = [kwargs["cages"]]
        if name in ("append", "crop", "cut"):
            kwargs["space"] = _space_of(window, op)
        getattr(editor, method)(**kwargs)
