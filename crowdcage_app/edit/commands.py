"""The undoable commands of an edit session (see :mod:`.history`).

Each keeps only what it needs to undo and redo bit for bit: the values it changed, or
the cage values (never mutated once built) it swaps.
"""

from __future__ import annotations

import numpy as np

from ..scene.model import Cage, Obstacles, Scene
from .history import Command


class ReplaceCages(Command):
    """Swap the scene's cage list (cages are values: never mutated once built)."""

    def __init__(self, label: str, before: list[Cage], after: list[Cage]) -> None:
        self.label, self.before, self.after = label, list(before), list(after)

    def do(self, scene: Scene) -> None:
        scene.cages = list(self.after)
        scene.notify("cages")

    def undo(self, scene: Scene) -> None:
        scene.cages = list(self.before)
        scene.notify("cages")


class ReplaceTrackRows(Command):
    """Set the row order of the time-track view, and the cage list that follows it
    (temporal cages sit at their tracks' rows)."""

    label = "sort tracks"

    def __init__(self, before: np.ndarray, after: np.ndarray, cages_before: list[Cage],
                 cages_after: list[Cage]) -> None:
        self.before, self.after = before.copy(), after.copy()
        self.cages_before, self.cages_after = list(cages_before), list(cages_after)

    def do(self, scene: Scene) -> None:
        self._set(scene, self.after, self.cages_after)

    def undo(self, scene: Scene) -> None:
        self._set(scene, self.before, self.cages_before)

    @staticmethod
    def _set(scene: Scene, rows: np.ndarray, cages: list[Cage]) -> None:
        moved = any(a is not b for a, b in zip(scene.cages, cages)) or len(scene.cages) != len(cages)
        scene.track_rows = rows.copy()
        scene.cages = list(cages)
        scene.notify("track_rows")
        if moved:
            scene.notify("cages")


class MoveCagePoints(Command):
    """New values for a cage's enclosed points and its deformed mesh.

    The step holds one copy of the values, the ones the scene does not have: it swaps
    them with the scene's on every do and undo (a linear history undoes a step only
    when the scene is as the step left it), which halves what a drag costs to keep.
    The commands of one gesture (its drag frames and the release) merge into one undo
    step: the first keeps the values from before the gesture, the last leaves the
    values after in the scene.  A command knows its gesture by number only: holding the
    gesture itself would keep its solver and update matrix (hundreds of MB on a big
    crowd) for as long as the step is in the history.
    """

    def __init__(self, label: str, gesture: int, field_name: str, indices: np.ndarray,
                 after: np.ndarray, cage_before: Cage, cage_after: Cage) -> None:
        self.label, self.gesture, self.field_name, self.indices = label, gesture, field_name, indices
        self.held = after
        self.cage_before, self.cage_after = cage_before, cage_after

    def _swap(self, scene: Scene, cage: Cage) -> None:
        values = getattr(scene, self.field_name)
        current = values[self.indices]           # a copy: fancy indexing
        values[self.indices] = self.held
        self.held = current
        scene.cages = [cage if c.id == cage.id else c for c in scene.cages]
        scene.notify(self.field_name)

    def do(self, scene: Scene) -> None:
        self._swap(scene, self.cage_after)

    def undo(self, scene: Scene) -> None:
        self._swap(scene, self.cage_before)

    def merge(self, later: Command) -> bool:
        if not (isinstance(later, MoveCagePoints) and later.gesture == self.gesture):
            return False
        # This step holds the values from before the gesture; the later one's (the frame
        # before it) are dropped.
        self.cage_after, self.label = later.cage_after, later.label
        return True


class AttachClip(Command):
    """Give a clip to characters, undoably: the scene's clip state before and after.

    Parameters
    ----------
    before, after : tuple
        ``(clips, clip_index, clip_phase)`` as :meth:`state` reads them.
    """

    label = "attach clip"

    def __init__(self, before: tuple, after: tuple) -> None:
        self.before, self.after = before, after

    @staticmethod
    def state(scene: Scene) -> tuple:
        """``(clips, clip_index, clip_phase)`` of ``scene``, copied."""
        return list(scene.clips), scene.clip_index.copy(), scene.clip_phase.copy()

    @staticmethod
    def _restore(scene: Scene, state: tuple) -> None:
        scene.clips, scene.clip_index, scene.clip_phase = list(state[0]), state[1].copy(), state[2].copy()
        scene.notify("clips")

    def do(self, scene: Scene) -> None:
        self._restore(scene, self.after)

    def undo(self, scene: Scene) -> None:
        self._restore(scene, self.before)


class ReplacePaths(Command):
    """New path points and times for the whole scene, and optionally new cages: one step.

    Parameters
    ----------
    label : str
    before, after : ((P, 2) float64, (P,) float64)
        Points and times.
    cages : (list of Cage, list of Cage), optional
        The cage list before and after (the stale cages rebuilt around the moved
        points), so that undo restores both in one step.
    """

    def __init__(self, label: str, before: tuple[np.ndarray, np.ndarray],
                 after: tuple[np.ndarray, np.ndarray],
                 cages: tuple[list[Cage], list[Cage]] | None = None) -> None:
        self.label = label
        self.before = (before[0].copy(), before[1].copy())
        self.after = (after[0].copy(), after[1].copy())
        self.cages = None if cages is None else (list(cages[0]), list(cages[1]))

    def _set(self, scene: Scene, values: tuple[np.ndarray, np.ndarray],
             cages: list[Cage] | None) -> None:
        scene.points = values[0].copy()
        scene.times = values[1].copy()
        scene.notify("points")
        scene.notify("times")
        if cages is not None:
            scene.cages = list(cages)
            scene.notify("cages")

    def do(self, scene: Scene) -> None:
        self._set(scene, self.after, None if self.cages is None else self.cages[1])

    def undo(self, scene: Scene) -> None:
        self._set(scene, self.before, None if self.cages is None else self.cages[0])


class ChangeFrames(Command):
    """New values of some frames' points and/or times, and a new cage list: one step.

    As :class:`MoveCagePoints`, the step holds one copy of the values (the ones the
    scene does not have) and swaps them with the scene's on every do and undo.

    Parameters
    ----------
    label : str
    indices : (k,) int64
        The frames (rows of ``scene.points`` / ``scene.times``).
    values : dict
        ``{"points": (k, 2) float64, "times": (k,) float64}``, either or both: after.
    cages : (list of Cage, list of Cage)
        The cage list before and after.
    """

    def __init__(self, label: str, indices: np.ndarray, values: dict[str, np.ndarray],
                 cages: tuple[list[Cage], list[Cage]]) -> None:
        self.label, self.indices = label, indices
        self.held = {name: np.array(value, dtype=np.float64) for name, value in values.items()}
        self.cages = (list(cages[0]), list(cages[1]))

    def _swap(self, scene: Scene, cages: list[Cage]) -> None:
        for name, held in self.held.items():
            values = getattr(scene, name)
            current = values[self.indices]       # a copy: fancy indexing
            values[self.indices] = held
            self.held[name] = current
        scene.cages = list(cages)
        for name in self.held:
            scene.notify(name)
        scene.notify("cages")

    def do(self, scene: Scene) -> None:
        self._swap(scene, self.cages[1])

    def undo(self, scene: Scene) -> None:
        self._swap(scene, self.cages[0])


#: The scene fields a change of its characters replaces (:class:`ReplaceCharacters`).
CHARACTER_FIELDS = ("names", "ids", "fps", "offsets", "points", "times", "spatial", "temporal",
                    "obstacles", "clips", "clip_index", "clip_phase", "cages", "track_rows")


class ReplaceCharacters(Command):
    """Characters added, removed or joined (paste, insert, delete, stitch), obstacles
    changed: the scene's character fields before and after, swapped as values.

    Parameters
    ----------
    label : str
    before, after : Scene
        ``after`` is a scene whose :data:`CHARACTER_FIELDS` the command sets; ``before``
        the scene as it is (its fields are taken, not copied: the scene's arrays are
        replaced by ``after``'s, never changed in place, while this step is done).
    """

    def __init__(self, label: str, before: Scene, after: Scene) -> None:
        self.label = label
        self.before = {name: getattr(before, name) for name in CHARACTER_FIELDS}
        self.after = {name: getattr(after, name) for name in CHARACTER_FIELDS}

    @staticmethod
    def _set(scene: Scene, values: dict) -> None:
        for name, value in values.items():
            setattr(scene, name, list(value) if isinstance(value, list) else value)
        scene.notify("characters")

    def do(self, scene: Scene) -> None:
        self._set(scene, self.after)

    def undo(self, scene: Scene) -> None:
        self._set(scene, self.before)


class ReplaceObstacles(Command):
    """The scene's obstacles before and after (values: never changed in place)."""

    def __init__(self, label: str, before: Obstacles, after: Obstacles) -> None:
        self.label, self.before, self.after = label, before, after

    def do(self, scene: Scene) -> None:
        scene.obstacles = self.after
        scene.notify("obstacles")

    def undo(self, scene: Scene) -> None:
        scene.obstacles = self.before
        scene.notify("obstacles")
