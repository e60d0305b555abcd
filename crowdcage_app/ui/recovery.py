"""Autosave for crash recovery: a copy of an unsaved scene in a recovery folder.

While a scene has unsaved changes the window calls :meth:`Recovery.autosave` every
minute (``$CROWDCAGE_AUTOSAVE_S`` seconds when set, :func:`autosave_interval_ms`); the copy is written on a background thread from a snapshot of the scene, so
the UI does not wait for the disk.  Saving the scene, or closing the window without a
crash (saved or discarded), removes the copy.  A copy still there at the next start
means the editor did not close normally: the window offers to restore it.

The folder is ``$CROWDCAGE_STATE_DIR/recovery`` when that variable is set, else
``~/.local/share/crowdcage/recovery``; tests pass their own.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import time
from pathlib import Path

from ..scene.fileformat import load_scene, save_scene
from ..scene.model import Scene, SceneError

AUTOSAVE_MS = 60_000
#: Seconds ``$CROWDCAGE_AUTOSAVE_S`` may set.
AUTOSAVE_RANGE = (0.1, 86_400.0)


def autosave_interval_ms() -> int:
    """The autosave interval: ``$CROWDCAGE_AUTOSAVE_S`` seconds, else a minute.

    Raises
    ------
    SceneError
        The variable is not a number of seconds in :data:`AUTOSAVE_RANGE`.
    """
    text = os.environ.get("CROWDCAGE_AUTOSAVE_S")
    if text is None:
        return AUTOSAVE_MS
    lo, hi = AUTOSAVE_RANGE
    try:
        seconds = float(text)
    except ValueError:
        seconds = float("nan")
    if not lo <= seconds <= hi:
        raise SceneError(f"CROWDCAGE_AUTOSAVE_S: must be seconds in [{lo:g}, {hi:g}], got {text!r}")
    return int(round(seconds * 1000))


def state_dir() -> Path:
    """Where the editor keeps its state (recovery copies, recent files)."""
    env = os.environ.get("CROWDCAGE_STATE_DIR")
    return Path(env) if env else Path.home() / ".local" / "share" / "crowdcage"


class Recovery:
    """Recovery copies in ``folder``, one per scene file (and one for untitled scenes)."""

    def __init__(self, folder: Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else state_dir() / "recovery"
        self._thread: threading.Thread | None = None
        self.last_error: str | None = None

    def copy_path(self, source: Path | None) -> Path:
        """The recovery copy of ``source`` (None: an untitled scene)."""
        if source is None:
            return self.folder / "untitled.crowd"
        key = hashlib.sha1(str(Path(source).resolve()).encode()).hexdigest()[:8]
        return self.folder / f"{Path(source).stem}-{key}.crowd"

    def autosave(self, scene: Scene, source: Path | None) -> None:
        """Write a copy of ``scene`` in the background (skipped while one is being written)."""
        if self._thread is not None and self._thread.is_alive():
            return
        snapshot = scene.snapshot()
        target = self.copy_path(source)
        note = {"source": str(source) if source else None, "saved_at": time.time()}
        self._thread = threading.Thread(target=self._write, args=(snapshot, target, note),
                                        daemon=True)
        self._thread.start()

    def _write(self, scene: Scene, target: Path, note: dict) -> None:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            save_scene(scene, target)
            target.with_suffix(".json").write_text(json.dumps(note), encoding="utf-8")
            self.last_error = None
        except (OSError, SceneError) as exc:
            self.last_error = str(exc)

    def wait(self) -> None:
        """Wait for a copy being written (before removing it, and in tests)."""
        if self._thread is not None:
            self._thread.join()

    def discard(self, source: Path | None) -> None:
        """Remove the copy of ``source``: it is saved, or its changes were dropped."""
        self.wait()
        copy = self.copy_path(source)
        for path in (copy, copy.with_suffix(".json")):
            path.unlink(missing_ok=True)

    def pending(self, source: Path | None) -> tuple[Path, float] | None:
        """The copy of ``source`` left by a crash and when it was written, or None."""
        copy = self.copy_path(source)
        if not copy.is_file():
            return None
        return copy, copy.stat().st_mtime

    def restore(self, source: Path | None) -> Scene:
        """Load the copy of ``source``; :class:`SceneError` if it is damaged."""
        return load_scene(self.copy_path(source))
