"""Edit scripts applied through the editor window, along the paths the mouse takes.

Each op of the registry (:data:`crowdcage_app.edit.registry.OPS`) runs as its tool or
menu entry runs it: :meth:`~.editor.Editor.run_op` (a job, with its progress dialog) or,
for the gesture ops (drag, release), the :class:`~.drag_controller.DragController` (the
solver thread, its previews, the commit on release).  The first failing op stops the
run with a :class:`ScriptError` naming it, as ``crowdcage edit`` does.
"""

from __future__ import annotations

from typing import Any

from ..edit.script import ScriptError, check_script
from ..scene.model import SceneError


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


def _apply(window, op: dict) -> None:
    editor, name = window.editor, op["op"]
    if name == "drag":
        if editor.now("drag", lambda: editor.session.cage(op["cage"])) is not None:
            window.drags.drive(op["cage"], op["handles"], list(op.get("pins", ())),
                               model=op.get("model"))
    elif name == "release":
        if not window.drags.drive_release(op["cage"]):
            editor.now("release", lambda: editor.session.release(op["cage"]))
    else:
        editor.run_op(name, op)
