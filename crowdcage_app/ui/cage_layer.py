"""The cages of one space drawn on one view, with the user's pins and interior handles.

A :class:`CageLayer` keeps one :class:`~.cage_item.CageItem` per cage of its space in
step with ``scene.cages`` and forwards the items' handle signals with the cage id.
Pins and interior point handles are editor state, not scene data: they are kept here
per cage id and survive edits that keep the cage's rest boundary (drags, undo of a
drag) and are dropped when the cage is rebuilt (cut, crop, append).  An interior
handle is stored as mean value coordinates w.r.t. the boundary it was placed on, so
it follows the cage through every deformation, as the enclosed points do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore

from ..edit import quality
from ..geometry.mvc import mean_value_coordinates
from ..scene.model import Cage
from .cage_item import INTERIOR, VERTEX, CageItem, Handle


def inside_polygon(point: tuple[float, float], polygon: np.ndarray) -> bool:
    """Even-odd test of ``point`` against the open polygon ``(m, 2)``."""
    x, y = point
    a, b = polygon, np.roll(polygon, -1, axis=0)
    crosses = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(crosses & (x < at)) % 2)


RANGE_SLACK = 1e-3   # a snapped edge lands on the bound up to rounding: not a problem


def problem_range(lo: float, hi: float) -> tuple[float, float]:
    """The ratio range drawn as fine: ``[lo, hi]`` widened by :data:`RANGE_SLACK`."""
    return lo * (1.0 - RANGE_SLACK), hi * (1.0 + RANGE_SLACK)


def polygon_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


@dataclass
class HandleState:
    """The user's handles on one cage: pinned vertices and interior point handles."""

    pinned: set[int] = field(default_factory=set)
    interior: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))   # (h, m) MVC
    interior_pinned: list[bool] = field(default_factory=list)

    def interior_points(self, boundary: np.ndarray) -> np.ndarray:
        """``(h, 2)`` positions of the interior handles for a boundary ``(m, 2)``."""
        return self.interior @ boundary if len(self.interior) else np.zeros((0, 2))


class CageLayer(QtCore.QObject):
    """CageItems for the cages of ``space`` on ``plot``.

    Signals carry the cage id first: ``drag_started(id, handle)``,
    ``drag_moved(id, handle, (x, y))``, ``drag_finished(id, handle, (x, y))``,
    ``drag_cancelled(id, handle)``, ``handle_clicked(id, handle)``.
    """

    drag_started = QtCore.Signal(str, object)
    drag_moved = QtCore.Signal(str, object, object)
    drag_finished = QtCore.Signal(str, object, object)
    drag_cancelled = QtCore.Signal(str, object)
    handle_clicked = QtCore.Signal(str, object)

    def __init__(self, plot: pg.PlotWidget, space: str,
                 parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.plot, self.space = plot, space
        self.items: dict[str, CageItem] = {}
        self.handles: dict[str, HandleState] = {}
        self.quality_range: tuple[float, float] | None = None   # None: overlay off
        self._interactive = True

    # -- keeping up with the scene ------------------------------------------------------
    def sync(self, cages: list[Cage], colors: Mapping[str, int],
             selected: Collection[str]) -> None:
        """Match the items to ``cages`` (those of this layer's space)."""
        mine = {c.id: c for c in cages if c.space == self.space}
        for cage_id in [k for k in self.items if k not in mine]:
            self.plot.removeItem(self.items.pop(cage_id))
            self.handles.pop(cage_id, None)
        for cage_id, cage in mine.items():
            item = self.items.get(cage_id)
            if item is None:
                item = self._new_item(cage_id)
            if item.cage is not cage:
                old = item.cage
                if old is None or not np.array_equal(old.boundary, cage.boundary):
                    self.handles[cage_id] = HandleState()
                item.set_cage(cage, cage.current_vertices)
            item.set_color_index(colors.get(cage_id, 0))
            item.set_selected(cage_id in selected)
            item.set_interactive(self._interactive)
            self.show_handles(cage_id)

    def _new_item(self, cage_id: str) -> CageItem:
        item = CageItem()
        item.drag_started.connect(lambda h: self.drag_started.emit(cage_id, h))
        item.drag_moved.connect(lambda h, p: self.drag_moved.emit(cage_id, h, p))
        item.drag_finished.connect(lambda h, p: self.drag_finished.emit(cage_id, h, p))
        item.drag_cancelled.connect(lambda h: self.drag_cancelled.emit(cage_id, h))
        item.handle_clicked.connect(lambda h: self.handle_clicked.emit(cage_id, h))
        self.plot.addItem(item)
        self.items[cage_id] = item
        self.handles[cage_id] = HandleState()
        return item

    def show_handles(self, cage_id: str, boundary: np.ndarray | None = None) -> None:
        """Redraw pins, interior handles and the stretch overlay of one cage.

        ``boundary (m, 2)`` is a preview boundary; by default the cage's current one.
        """
        item, state = self.items[cage_id], self.handles[cage_id]
        cage = item.cage
        boundary = cage.current_boundary if boundary is None else boundary
        item.set_pinned(sorted(state.pinned))
        item.set_interior_handles(state.interior_points(boundary),
                                  pinned=np.array(state.interior_pinned, dtype=bool))
        if self.quality_range is None:
            item.set_edge_ratios(None)
        else:
            ratios = quality.edge_ratios(dataclasses.replace(cage, deformed=boundary))
            item.set_edge_ratios(ratios, *problem_range(*self.quality_range))

    def preview(self, cage_id: str, mesh: np.ndarray, points: dict[int, np.ndarray]) -> None:
        """Draw a cage at a solved mesh ``(n, 2)`` that is not in the scene yet.

        ``points``: interior handle index -> where the solve put it (the gesture's
        point handles); the others follow the boundary by their coordinates.  One
        redraw of the item per frame: pins cannot change during a drag.
        """
        item, state = self.items[cage_id], self.handles[cage_id]
        interior = state.interior_points(mesh[:len(item.cage.boundary)])
        for j, position in points.items():
            interior[j] = position
        item.set_deformed(mesh, interior=interior, moving=True)
        if self.quality_range is not None:
            ratios = quality.edge_ratios(dataclasses.replace(item.cage, deformed=mesh))
            item.set_edge_ratios(ratios, *problem_range(*self.quality_range))

    def place_interior(self, cage_id: str, points: dict[int, np.ndarray],
                       boundary: np.ndarray) -> None:
        """Keep interior handles where a committed drag put them, for the cage's new
        ``boundary (m, 2)`` (a local deformation moves them off the boundary's map)."""
        state = self.handles[cage_id]
        for j, position in points.items():
            state.interior[j] = mean_value_coordinates(np.asarray(position).reshape(1, 2),
                                                       boundary)[0]
        self.show_handles(cage_id, boundary)

    def restore(self, cage_id: str) -> None:
        """Draw a cage as the scene has it again (a preview was dropped)."""
        if cage_id in self.items:
            self.items[cage_id].set_deformed(self.items[cage_id].cage.current_vertices)
            self.show_handles(cage_id)

    def set_interactive(self, interactive: bool) -> None:
        self._interactive = bool(interactive)
        for item in self.items.values():
            item.set_interactive(interactive)

    # -- handles --------------------------------------------------------------------------
    def toggle_pin(self, cage_id: str, handle: Handle) -> None:
        state = self.handles[cage_id]
        if handle.kind == VERTEX:
            state.pinned ^= {handle.index}
        else:
            state.interior_pinned[handle.index] = not state.interior_pinned[handle.index]
        self.show_handles(cage_id)

    def add_interior(self, cage_id: str, point: tuple[float, float]) -> None:
        """A new interior point handle at ``point`` (inside the cage)."""
        state, boundary = self.handles[cage_id], self.items[cage_id].cage.current_boundary
        weights = mean_value_coordinates(np.array([point], dtype=np.float64), boundary)
        state.interior = np.vstack([state.interior.reshape(-1, len(boundary)), weights])
        state.interior_pinned.append(False)
        self.show_handles(cage_id)

    def point_handles(self, cage_id: str, dragged: Handle) -> list[int]:
        """Interior handle indices in the order :meth:`handle_specs` lists point handles."""
        state = self.handles[cage_id]
        first = [dragged.index] if dragged.kind == INTERIOR else []
        return first + [j for j, p in enumerate(state.interior_pinned)
                        if p and not (dragged.kind == INTERIOR and j == dragged.index)]

    def handle_specs(self, cage_id: str, dragged: Handle, to: tuple[float, float]
                     ) -> tuple[list[dict], list[dict]]:
        """The dragged handle and the pins in the session's script form."""
        state, item = self.handles[cage_id], self.items[cage_id]
        inner = state.interior_points(item.cage.current_boundary)
        target = [float(to[0]), float(to[1])]
        if dragged.kind == VERTEX:
            handles = [{"vertex": dragged.index, "to": target}]
        else:
            handles = [{"point": inner[dragged.index].tolist(), "to": target}]
        pins = [{"vertex": v} for v in sorted(state.pinned)
                if not (dragged.kind == VERTEX and v == dragged.index)]
        pins += [{"point": inner[j].tolist()} for j, p in enumerate(state.interior_pinned)
                 if p and not (dragged.kind == INTERIOR and j == dragged.index)]
        return handles, pins

    # -- look-ups ------------------------------------------------------------------------------
    def cage_at(self, point: tuple[float, float]) -> str | None:
        """The smallest cage whose drawn boundary holds ``point``, None if none does."""
        hits = [(polygon_area(b), cage_id) for cage_id, item in self.items.items()
                if inside_polygon(point, b := item.vertices[:len(item.cage.boundary)])]
        return min(hits)[1] if hits else None
