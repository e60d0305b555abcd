"""One scene being edited: the session, the selection, and what each tool gesture does.

The :class:`Editor` turns gestures and actions into :class:`EditSession` calls and
redraws both views when the scene announces a change; it never changes the scene
itself.  Cage operations that build cages (lasso, append, crop, cut, merge, convert)
and collision avoidance are prepared as jobs off the UI thread (:mod:`.jobs`,
``session.prepare_*``, which change nothing) and committed on it; a cancelled one is
dropped, so the scene and the undo/redo history stay as they were.  Cheap edits
(delete, sort, undo) run at once.  Failures reach :attr:`Editor.error` as a title and
the session's one-line reason; the scene is then unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from PySide6 import QtCore

from ..edit.collision_edit import summary as collision_summary
from ..edit.session import EditSession, Prepared
from ..scene.model import SceneError
from . import style
from .cage_layer import CageLayer
from .jobs import JobRunner
from .scene_events import SessionEvents
from .spatial_view import SpatialView, faded_rgb
from .track_view import TrackView

PICK_RADIUS_PX = 6.0   # a click this close to a path selects its character
SPACES = ("spatial", "temporal")


class Editor(QtCore.QObject):
    """Edits ``session`` through the spatial and track views.

    Signals
    -------
    selection_changed()
    error(str, str)
        Title and one-line reason of a refused edit.
    message(str)
        A short status line ("lasso: cage c1, 420 points").
    """

    selection_changed = QtCore.Signal()
    error = QtCore.Signal(str, str)
    message = QtCore.Signal(str)

    def __init__(self, session: EditSession, spatial: SpatialView, track: TrackView,
                 jobs: JobRunner, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.session, self.spatial, self.track, self.jobs = session, spatial, track, jobs
        self.colors: dict[str, int] = {}
        self.selected_cages: list[str] = []
        self.selected_characters: set[int] = set()
        self.layers = {"spatial": CageLayer(spatial, "spatial", self),
                       "temporal": CageLayer(track, "temporal", self)}
        self.events = SessionEvents(session, self)
        self.events.scene_changed.connect(self._scene_changed)
        spatial.set_scene(session.scene)
        track.set_scene(session.scene)
        self.refresh()

    def close(self) -> None:
        """Detach from the views and the session (another scene is being opened)."""
        self.events.detach()
        for layer in self.layers.values():
            layer.sync([], {}, ())
        for cage_id in list(self.colors):
            self.track.clear_highlight(f"cage:{cage_id}")
        self.track.clear_highlight("selection")

    @property
    def scene(self):
        return self.session.scene

    # -- drawing --------------------------------------------------------------------------
    def _scene_changed(self, what: str) -> None:
        if what == "points":
            self.spatial.refresh_points()
            self._sync_layers()
        elif what == "track_rows":
            self.track.refresh_rows()
        elif what == "times":
            self.track.refresh()
            self.spatial.refresh_points()
        else:
            self.refresh()

    def refresh(self) -> None:
        """Redraw cages, colours and selection in both views (no re-framing)."""
        ids = {c.id for c in self.scene.cages}
        for gone in [k for k in self.colors if k not in ids]:
            del self.colors[gone]
            self.track.clear_highlight(f"cage:{gone}")
        for cage in self.scene.cages:
            if cage.id not in self.colors:
                used = set(self.colors.values())
                self.colors[cage.id] = next(k for k in range(len(ids) + len(style.CAGE_RGB))
                                            if k not in used)
        kept = [c for c in self.selected_cages if c in ids]
        if kept != self.selected_cages:
            self.selected_cages = kept
            self.selection_changed.emit()
        self.spatial.set_look(self.colors, self.selected_cages, self.selected_characters)
        self._sync_layers()
        anything = bool(self.selected_cages or self.selected_characters)
        for cage in self.scene.cages:
            rgb = style.cage_rgb(self.colors[cage.id])
            focus = not anything or cage.id in self.selected_cages
            self.track.set_highlight(cage.point_indices, f"cage:{cage.id}",
                                     rgb if focus else faded_rgb(rgb))
        chars = sorted(c for c in self.selected_characters if c < self.scene.n_characters)
        rows = np.concatenate([np.r_[self.scene.frames(c)] for c in chars]) if chars else []
        self.track.set_highlight(rows, "selection")

    def _sync_layers(self) -> None:
        for layer in self.layers.values():
            layer.sync(self.scene.cages, self.colors, self.selected_cages)

    def set_quality_overlay(self, on: bool) -> None:
        """Colour over-stretched cage edges red (outside the snapback ranges)."""
        params = self.session.params
        self.layers["spatial"].quality_range = params.edge_ratio if on else None
        self.layers["temporal"].quality_range = params.interval_ratio if on else None
        for layer in self.layers.values():
            for cage_id in layer.items:
                layer.show_handles(cage_id)

    # -- selection ----------------------------------------------------------------------------
    def select(self, cages: list[str] = (), characters: set[int] = frozenset(),
               add: bool = False) -> None:
        """Replace the selection (or toggle into it with ``add``) and redraw."""
        if add:
            for c in cages:
                (self.selected_cages.remove if c in self.selected_cages
                 else self.selected_cages.append)(c)
            self.selected_characters ^= set(characters)
        else:
            self.selected_cages, self.selected_characters = list(cages), set(characters)
        self.refresh()
        self.selection_changed.emit()

    def click(self, space: str, point: tuple[float, float], add: bool) -> None:
        """Select what is under a click: a cage, else the nearest path, else nothing."""
        cage_id = self.layers[space].cage_at(point)
        if cage_id is not None:
            self.select([cage_id], add=add)
            return
        character = self._character_at(space, point)
        self.select(characters={character} if character is not None else set(), add=add)

    def _character_at(self, space: str, point: tuple[float, float]) -> int | None:
        scene = self.scene
        if scene.n_points == 0:
            return None
        if space == "temporal":
            c = self.track.character_at(point[1])
            inside = c is not None and scene.track(c)[0] <= point[0] <= scene.track(c)[-1]
            return c if inside else None
        pts = self.spatial.drawn_points
        dist = np.hypot(pts[:, 0] - point[0], pts[:, 1] - point[1])
        k = int(np.argmin(dist))
        radius = PICK_RADIUS_PX * self.spatial.getViewBox().viewPixelSize()[0]
        return int(np.searchsorted(scene.offsets, k, side="right") - 1) if dist[k] <= radius else None

    def target_cage(self, space: str, what: str, line: np.ndarray | None = None) -> str | None:
        """The cage an operation applies to: the one selected cage of ``space``.

        For a cut with nothing selected, the first cage of ``space`` that a point of
        ``line`` lies in.  None (and an error shown) when there is no such cage.
        """
        mine = [c for c in self.selected_cages if self.session.cage(c).space == space]
        if len(mine) == 1:
            return mine[0]
        if line is not None and not mine:
            for point in line:
                hit = self.layers[space].cage_at((float(point[0]), float(point[1])))
                if hit is not None:
                    return hit
        self.error.emit(what.capitalize(), f"{what}: select one {space} cage first"
                        + (" (or draw across one)" if line is not None else ""))
        return None

    # -- edits ------------------------------------------------------------------------------------
    def run(self, what: str, prepare: Callable[[], Prepared],
            then: Callable[[Any], None] | None = None,
            summary: Callable[[Any], str] | None = None) -> bool:
        """Prepare an edit as a job, commit it here, then ``then(result)``; False when busy.

        ``prepare`` is a ``session.prepare_*`` call: it runs off the UI thread and
        changes nothing, so a cancelled job's edit is simply not committed.  The status
        message is ``"what: summary(result)"``, or ``"what: done"``.
        """
        def done(prepared: Prepared) -> None:
            try:
                result = self.session.commit(prepared)
            except SceneError as exc:
                self.error.emit(f"Cannot {what}", str(exc))
                return
            if then is not None:
                then(result)
            self.message.emit(f"{what}: {summary(result) if summary is not None else 'done'}")

        return self.jobs.run(f"{what.capitalize()}...", prepare, done,
                             lambda text: self.error.emit(f"Cannot {what}", text),
                             lambda _: self.message.emit(f"{what}: cancelled"))

    def now(self, what: str, fn: Callable[[], Any]) -> Any:
        """Run a cheap session call on the UI thread; errors go to :attr:`error`."""
        try:
            return fn()
        except SceneError as exc:
            self.error.emit(f"Cannot {what}", str(exc))
            return None

    def lasso(self, space: str, polygon: np.ndarray, **options: Any) -> bool:
        """A new cage around the free points inside ``polygon`` (session ``lasso`` options)."""
        return self.run("lasso",
                        lambda: self.session.prepare_lasso(polygon, space=space, **options),
                        lambda cage_id: self.select([cage_id]))

    def append(self, space: str, polygon: np.ndarray, cage_id: str | None = None) -> bool:
        cage_id = cage_id or self.target_cage(space, "append")
        return cage_id is not None and self.run(
            "append", lambda: self.session.prepare_append(cage_id, polygon))

    def crop(self, space: str, polygon: np.ndarray, cage_id: str | None = None) -> bool:
        cage_id = cage_id or self.target_cage(space, "crop")
        return cage_id is not None and self.run(
            "crop", lambda: self.session.prepare_crop(cage_id, polygon))

    def cut(self, space: str, line: np.ndarray, cage_id: str | None = None,
            ids: list[str] | None = None) -> bool:
        cage_id = cage_id or self.target_cage(space, "cut", line)
        return cage_id is not None and self.run(
            "cut", lambda: self.session.prepare_cut(cage_id, line, ids),
            lambda halves: self.select(list(halves)))

    def merge(self, cages: list[str] | None = None, cage_id: str | None = None) -> bool:
        a_b = cages or self.selected_cages
        if len(a_b) != 2:
            self.error.emit("Merge", "merge: select exactly two cages (Shift+click the second)")
            return False
        return self.run("merge", lambda: self.session.prepare_merge(a_b[0], a_b[1], cage_id),
                        lambda new: self.select([new]))

    def convert(self, cage_id: str | None = None, new_id: str | None = None) -> bool:
        cage_id = cage_id or (self.selected_cages[0] if len(self.selected_cages) == 1 else None)
        if cage_id is None:
            self.error.emit("Convert", "convert: select one cage first")
            return False
        return self.run("convert", lambda: self.session.prepare_convert(cage_id, new_id),
                        lambda new: self.select([new]))

    def delete(self, cages: list[str] | None = None) -> None:
        for cage_id in list(cages or self.selected_cages):
            self.now("delete the cage", lambda c=cage_id: self.session.delete_cage(c))

    def sort_tracks(self, key: str, **options: Any) -> None:
        """Re-order the tracks (``key`` of ``session.sort_tracks``); timing uses the selection."""
        if key == "timing" and "cage" not in options and self.selected_cages:
            options["cage"] = self.selected_cages[0]
        remade = self.now("sort the tracks", lambda: self.session.sort_tracks(key, **options))
        if remade:
            self.message.emit(f"sort tracks: temporal cage {', '.join(remade)} made anew around "
                              f"its tracks at their new rows (its rest shape is the one now)")

    def reorder_rows(self, order: list[int]) -> None:
        """A row dragged in the track view: the new top-to-bottom order."""
        self.sort_tracks("explicit", order=order)

    def resolve_collisions(self, **options: Any) -> bool:
        """Collision avoidance over the whole scene, as a job (seconds on dense crowds).

        A cancel stops the iterations at the next one (``cancel`` of the session call).
        """
        return self.run("resolve collisions",
                        lambda: self.session.prepare_avoid_collisions(
                            cancel=lambda: self.jobs.cancelled, **options),
                        summary=collision_summary)

    def resolve_overlap(self, cages: list[str] | None = None, keep: str = "original",
                        **options: Any) -> bool:
        """Part the characters of the selected cages laid over each other, as a job."""
        chosen = cages or self.selected_cages
        if len(chosen) < 2:
            self.error.emit("Resolve Overlap",
                            "resolve overlap: select two or more cages (Shift+click the others)")
            return False
        return self.run("resolve overlap",
                        lambda: self.session.prepare_resolve_overlap(
                            chosen, keep=keep, cancel=lambda: self.jobs.cancelled, **options),
                        lambda report: self.select([report["cages"]["id"]]
                                                   if keep == "merged" else chosen),
                        summary=collision_summary)

    def boundary_interactions(self) -> str:
        """The setting of the one selected spatial cage, or that new cages get."""
        cages = [self.session.cage(c) for c in self.selected_cages]
        if len(cages) == 1 and cages[0].space == "spatial":
            return cages[0].boundary_interactions
        return self.session.params.boundary_interactions

    def set_boundary_interactions(self, mode: str) -> bool:
        """The menu's setting: on the selected spatial cage, or for new cages when no
        spatial cage is selected."""
        cages = [c for c in self.selected_cages if self.session.cage(c).space == "spatial"]
        if not cages:
            self.session.params.boundary_interactions = mode
            self.message.emit(f"new cages: boundary interactions {mode}")
            return True
        if len(cages) > 1:
            self.error.emit("Boundary Interactions",
                            "boundary interactions: select one spatial cage")
            return False
        return self.set_cage(cages[0], mode)

    def set_cage(self, cage_id: str, mode: str) -> bool:
        """What a spatial cage's drags do with interactions at its boundary: one undo
        step, as a job (``carry`` rebuilds the cage); nothing when it is so already."""
        cage = self.now("set the cage", lambda: self.session.cage(cage_id))
        if cage is None:
            return False
        if cage.boundary_interactions == mode:
            return True
        return self.run(f"boundary interactions of {cage_id}",
                        lambda: self.session.prepare_set_cage(cage_id, mode),
                        summary=lambda _: mode)

    def undo(self) -> bool:
        return bool(self.now("undo", self.session.undo))

    def redo(self) -> bool:
        return bool(self.now("redo", self.session.redo))
