"""One step back or forward in the session's history; nothing to undo is a no-op."""

from __future__ import annotations

from ..registry import OpSpec, register

register(OpSpec("undo", (), "one step back", apply=lambda s: s.undo(), job=False))
register(OpSpec("redo", (), "one step forward", apply=lambda s: s.redo(), job=False))
