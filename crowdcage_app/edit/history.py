"""Undoable commands and the one history they live on (the glue pattern).

Every user action is a :class:`Command` with ``do`` and ``undo``.  A gesture that
produces many commands (the moves of one drag) is merged into one undo step: a
command whose :meth:`Command.merge` accepts the next one absorbs it.

The history has a budget, as glue's and Blender's have: at most ``max_steps`` undo
steps, and at most ``max_bytes`` of arrays that the steps hold and the scene does not
(a drag's values from before it, the cages an operation replaced); the oldest steps go
first, and :attr:`History.trimmed` counts them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Iterator

import numpy as np

from ..scene.events import Signal

#: Default budget: undo steps, and bytes of arrays held by the history alone.
MAX_STEPS = 200
MAX_BYTES = 1 << 30
#: The largest budget accepted (a number past this is a typo, not a wish).
STEPS_LIMIT, BYTES_LIMIT = 100_000, 1 << 40


class Command:
    """One undoable change of a scene.  Subclasses implement :meth:`do` and :meth:`undo`."""

    label = "edit"

    def do(self, scene: Any) -> None:
        raise NotImplementedError

    def undo(self, scene: Any) -> None:
        raise NotImplementedError

    def merge(self, later: "Command") -> bool:
        """Absorb ``later`` (already done) into this command; False if it is a new step."""
        return False


class History:
    """Linear undo/redo stack over one scene; emits ``changed`` after every move."""

    def __init__(self, scene: Any, max_steps: int = MAX_STEPS, max_bytes: int = MAX_BYTES) -> None:
        self.scene = scene
        self._done: list[Command] = []
        self._undone: list[Command] = []
        self.changed = Signal()
        self.trimmed = 0
        self.set_budget(max_steps, max_bytes)

    def set_budget(self, max_steps: int, max_bytes: int) -> None:
        """At most ``max_steps`` undo steps (>= 1) and ``max_bytes`` (>= 0) held by them;
        the oldest steps over it go at once.

        Raises
        ------
        ValueError
            A budget out of range (one line naming it).
        """
        if (isinstance(max_steps, bool) or not isinstance(max_steps, int)
                or not 1 <= max_steps <= STEPS_LIMIT):
            raise ValueError(f"history steps: must be an integer in 1..{STEPS_LIMIT}, "
                             f"got {max_steps!r}")
        if not (isinstance(max_bytes, (int, float)) and np.isfinite(max_bytes)
                and 0 <= max_bytes <= BYTES_LIMIT):
            raise ValueError(f"history memory: must be a size in 0..{BYTES_LIMIT // 2**20} MB, "
                             f"got {max_bytes!r} bytes")
        self.max_steps, self.max_bytes = max_steps, int(max_bytes)
        self._trim()

    def push(self, command: Command, merge: bool = False) -> None:
        """Do ``command`` and record it (merged into the last step when ``merge``).

        If ``do`` raises, nothing is recorded; the command must leave the scene as it
        was when it fails.  Then the oldest steps over the budget go.
        """
        command.do(self.scene)
        self._undone.clear()
        if not (merge and self._done and self._done[-1].merge(command)):
            self._done.append(command)
            self._trim()
        self.changed.emit(command.label)

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays the undo and redo steps hold that the scene does not."""
        return self._held_bytes(self._done + self._undone)

    def _held_bytes(self, commands: list[Command]) -> int:
        in_scene = {id(a) for a in _arrays(self.scene)}
        held = {id(a): a.nbytes for c in commands for a in _arrays(c) if id(a) not in in_scene}
        return sum(held.values())

    def _trim(self) -> None:
        """Drop the oldest undo steps while over the budget (never the newest one)."""
        drop = max(0, len(self._done) - self.max_steps)
        while (len(self._done) - drop > 1
               and self._held_bytes(self._done[drop:] + self._undone) > self.max_bytes):
            drop += 1
        if drop:
            del self._done[:drop]
            self.trimmed += drop

    def undo(self) -> bool:
        """Undo the last step; a no-op returning False when there is none."""
        if not self._done:
            return False
        command = self._done.pop()
        command.undo(self.scene)
        self._undone.append(command)
        self.changed.emit(command.label)
        return True

    def redo(self) -> bool:
        """Redo the last undone step; a no-op returning False when there is none."""
        if not self._undone:
            return False
        command = self._undone.pop()
        command.do(self.scene)
        self._done.append(command)
        self.changed.emit(command.label)
        return True

    @property
    def can_undo(self) -> bool:
        return bool(self._done)

    @property
    def can_redo(self) -> bool:
        return bool(self._undone)

    def labels(self) -> list[str]:
        """Labels of the steps that can be undone, oldest first."""
        return [c.label for c in self._done]


def _arrays(obj: Any, depth: int = 4) -> Iterator[np.ndarray]:
    """The numpy arrays an object holds: its fields, and those of the dataclasses,
    lists, tuples and dicts in them, ``depth`` levels down (a command's values and the
    cages it keeps; a scene's paths and cages)."""
    if isinstance(obj, np.ndarray):
        yield obj
        return
    if depth == 0:
        return
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        values = [getattr(obj, f.name) for f in dataclasses.fields(obj)]
    elif isinstance(obj, (list, tuple)):
        values = list(obj)
    elif isinstance(obj, dict):
        values = list(obj.values())
    elif isinstance(obj, Command):
        values = list(vars(obj).values())
    else:
        return
    for value in values:
        yield from _arrays(value, depth - 1)
