"""One scene being edited: the session, the selection, and what each tool gesture does.

The :class:`Editor` turns gestures and actions into :class:`EditSession` calls and
redraws both views when the scene announces a change; it never changes the scene
itself.  Every edit is a registered op (:mod:`crowdcage_app.edit.registry`): the tools
and menu entries fill in its fields and :meth:`Editor.run_op` runs it.  Ops that build
cages or move many points are prepared as jobs off the UI thread (:mod:`.jobs`; a
prepare changes nothing) and committed on it; a cancelled one is dropped, so the scene
and the undo/redo history stay as they were.  Cheap edits (delete, sort, undo) run at
once.  Failures reach :attr:`Editor.error` as a title and
the session's one-line reason; the scene is then unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from PySide6 import QtCore

from ..edit.registry import menu_entry, operations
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
            self.spatial.refresh_points(times=True)
        elif what == "obstacles":
            self.spatial.refresh_obstacles()
        elif what == "characters":          # added, removed or joined
            # The highlights hold point rows of the scene before: gone before a redraw.
            for cage_id in self.colors:
                self.track.clear_highlight(f"cage:{cage_id}")
            self.track.clear_highlight("selection")
            self.selected_characters = {c for c in self.selected_characters
                                        if c < self.scene.n_characters}
            self.spatial.set_scene(self.scene, fit=False)
            self.track.set_scene(self.scene, fit=False)
            self.refresh()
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

    def run_op(self, name: str, fields: dict[str, Any]) -> bool:
        """Run the registered op ``name`` (:mod:`crowdcage_app.edit.registry`) with its
        script ``fields``; False when it was refused (the error shown) or the editor is busy.

        A ``job`` op is prepared off the UI thread and committed here; the others run at once.
        """
        spec = operations()[name]
        what = spec.what
        try:
            arguments = spec.arguments(fields)
        except SceneError as exc:
            self.error.emit(f"Cannot {what}", str(exc))
            return False
        if spec.apply is not None:
            return self.now(what, lambda: spec.apply(self.session, **arguments)) is not None
        if spec.cancellable:
            arguments["cancel"] = lambda: self.jobs.cancelled
        then = (lambda result: self.select(spec.selects(result))) if spec.selects else None
        if spec.job:
            return self.run(what, lambda: spec.prepare(self.session, **arguments), then,
                            spec.summary)
        try:
            result = self.session.commit(spec.prepare(self.session, **arguments))
        except SceneError as exc:
            self.error.emit(f"Cannot {what}", str(exc))
            return False
        if then is not None:
            then(result)
        if spec.summary is not None:
            self.message.emit(f"{what}: {spec.summary(result)}")
        return True

    def entry_ready(self, entry_name: str) -> bool:
        """The selection is what the menu entry needs; else False, the need shown."""
        spec, entry = menu_entry(entry_name)
        n = len(self.selected_cages)
        need = {"cage": (n == 1, "select one cage first"),
                "each": (n >= 1, "select a cage first"),
                "two": (n == 2, "select exactly two cages (Shift+click the second)"),
                "from_to": (n == 2, "select the cage the paths end in, then Shift+click the "
                                    "one where they go on"),
                "several": (n >= 2, "select two or more cages (Shift+click the others)")}
        ok, hint = need.get(entry.selection, (True, ""))
        if not ok:
            self.error.emit(entry.text.replace("&", "").rstrip("."), f"{spec.what}: {hint}")
        return ok

    def run_entry(self, entry_name: str, fields: dict[str, Any] | None = None) -> bool:
        """Run a menu entry's op on the selection its entry asks for (plus ``fields``)."""
        if not self.entry_ready(entry_name):
            return False
        spec, entry = menu_entry(entry_name)
        chosen = list(self.selected_cages)
        fields = {**entry.fixed, **(fields or {})}
        if entry.selection == "each":
            return all([self.run_op(spec.name, {**fields, "cage": c}) for c in chosen])
        if entry.selection == "cage":
            fields["cage"] = chosen[0]
        elif entry.selection in ("two", "several"):
            fields["cages"] = chosen
        elif entry.selection == "from_to":
            fields["from"], fields["to"] = chosen
        return self.run_op(spec.name, fields)

    def lasso(self, space: str, polygon: np.ndarray, **fields: Any) -> bool:
        """A new cage around the free points inside ``polygon`` (more ``lasso`` op fields)."""
        return self.run_op("lasso", {**fields, "polygon": polygon, "space": space})

    def append(self, space: str, polygon: np.ndarray) -> bool:
        """The free points inside ``polygon`` join the selected cage of ``space``."""
        cage_id = self.target_cage(space, "append")
        return cage_id is not None and self.run_op("append", {"cage": cage_id, "polygon": polygon})

    def crop(self, space: str, polygon: np.ndarray) -> bool:
        """The selected cage of ``space`` keeps only its points inside ``polygon``."""
        cage_id = self.target_cage(space, "crop")
        return cage_id is not None and self.run_op("crop", {"cage": cage_id, "polygon": polygon})

    def cut(self, space: str, line: np.ndarray) -> bool:
        """Cut the selected cage (or the first one ``line`` crosses) along ``line``."""
        cage_id = self.target_cage(space, "cut", line)
        return cage_id is not None and self.run_op("cut", {"cage": cage_id, "line": line})

    def sort_tracks(self, key: str, **fields: Any) -> bool:
        """Re-order the tracks (the ``sort_tracks`` op); timing uses the selected cage."""
        if key == "timing" and "cage" not in fields and self.selected_cages:
            fields["cage"] = self.selected_cages[0]
        return self.run_op("sort_tracks", {**fields, "key": key})

    def reorder_rows(self, order: list[int]) -> None:
        """A row dragged in the track view: the new top-to-bottom order."""
        self.sort_tracks("explicit", order=order)

    def resolve_collisions(self, **fields: Any) -> bool:
        """Collision avoidance over the whole scene (the ``avoid_collisions`` op), as a job."""
        return self.run_op("avoid_collisions", fields)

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
        return self.run_op("set_cage", {"cage": cages[0], "boundary_interactions": mode})

    def undo(self) -> bool:
        return bool(self.now("undo", self.session.undo))

    def redo(self) -> bool:
        return bool(self.now("redo", self.session.redo))
