"""Start the editor: a QApplication around one :class:`MainWindow`."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

from PySide6 import QtWidgets

from ..edit.script import load_script
from ..geometry.mvc import warm_up
from ..scene.fileformat import load_scene
from ..scene.model import SceneError
from .main_window import MainWindow
from .script_runner import apply_script

SCREENSHOT_SIZE = (1280, 860)


def install_error_dialog(window: MainWindow) -> None:
    """Uncaught errors in the event loop go to ``window.internal_error`` (and the
    traceback to stderr) instead of only to the terminal."""
    def hook(kind, value, tb):
        sys.__excepthook__(kind, value, tb)
        if issubclass(kind, Exception):
            window.internal_error(value)
    sys.excepthook = hook


def run_editor(scene_path: Path, screenshot: Path | None = None, script: Path | None = None,
               state: Path | None = None) -> int:
    """Open ``scene_path`` in the editor.

    With ``script``, apply that edit script through the editor's tools; with
    ``screenshot``, render the window (at least 1280 x 800) to that PNG and quit.

    Raises
    ------
    SceneError
        The scene or the script cannot be read, or an op of the script failed (one
        line naming it); no screenshot is written then.
    """
    scene = load_scene(scene_path)
    ops = {"ops": load_script(script)} if script is not None else None
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    app.setApplicationName("CrowdCage")
    window = MainWindow(scene, scene_path, state=state)
    install_error_dialog(window)
    window.resize(*SCREENSHOT_SIZE)
    window.show()
    app.processEvents()
    try:
        if ops is not None:
            apply_script(window, ops)
        if screenshot is None:
            if ops is None:
                window.offer_recovery()
            threading.Thread(target=warm_up, name="warm-up", daemon=True).start()
            return app.exec()
        app.processEvents()
        if not window.grab().save(str(screenshot)):
            raise SceneError(f"cannot write screenshot {screenshot}")
        return 0
    finally:
        if screenshot is not None:
            window.dirty = False      # an unattended run: nothing to ask about
            window.close()
