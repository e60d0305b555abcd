"""The editing tools: one active at a time, each working in both views.

- ``select`` (V): click a cage or a path to select it (Shift adds), drag handles.
- ``lasso`` (L): draw around points; in the track view it makes a temporal cage.
- ``append`` (Shift+L), ``crop`` (X): a lasso applied to the selected cage.
- ``cut`` (C): an open polyline across a cage.
- ``pin`` (P): click a handle to pin or unpin it, click inside a cage to add an
  interior point handle.
- ``obstacle`` (O): draw an obstacle in the spatial view, click one to select it, drag
  it, Delete removes it (:mod:`.obstacle_tool`).
- ``follow`` (W): draw the curve the selected group walks along (:mod:`.follow_tool`).

With ``select``, the one selected spatial cage also shows the transform gizmo
(:mod:`.transform_gizmo`): move, turn and scale its group.

Lasso-like tools use one :class:`~.lasso_tool.LassoTool` per view; while one is on, a
left drag draws instead of panning.  Clicks the views' items did not take are read
from pyqtgraph's ``sigMouseClicked``.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore

from .drag_controller import DragController
from .editor import Editor
from .follow_tool import FollowTool
from .lasso_tool import LassoTool
from .obstacle_tool import ObstacleTool
from .transform_gizmo import TransformGizmo

TOOLS = ("select", "lasso", "append", "crop", "cut", "pin", "obstacle", "follow")
LINE_TOOLS = ("lasso", "append", "crop", "cut", "obstacle", "follow")
#: Tools drawn in the spatial view only.
SPATIAL_TOOLS = ("obstacle", "follow")
_LEFT = QtCore.Qt.MouseButton.LeftButton
_SHIFT = QtCore.Qt.KeyboardModifier.ShiftModifier


class ToolController(QtCore.QObject):
    """Routes the gestures of the current tool to the editor.

    Signals
    -------
    tool_changed(str)
    """

    tool_changed = QtCore.Signal(str)

    def __init__(self, editor: Editor, drags: DragController,
                 parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.editor, self.drags = editor, drags
        self.tool = "select"
        self.lassos: dict[str, LassoTool] = {}
        self._clicks = []
        for space, view in (("spatial", editor.spatial), ("temporal", editor.track)):
            tool = LassoTool(view, parent=self)
            tool.finished.connect(lambda line, s=space: self._line(s, line))
            self.lassos[space] = tool
            slot = (lambda ev, s=space, v=view: self._click(s, v, ev))
            view.scene().sigMouseClicked.connect(slot)
            self._clicks.append((view, slot))
        for layer in editor.layers.values():
            layer.handle_clicked.connect(self._handle_clicked)
        self.gizmo = TransformGizmo(editor, self)
        self.obstacles = ObstacleTool(editor, self)
        self.follow = FollowTool(editor, self.lassos["spatial"], self)

    def close(self) -> None:
        """Stop listening to the views (the editor is going away)."""
        self.gizmo.close()
        self.obstacles.close()
        self.follow.close()
        for lasso in self.lassos.values():
            lasso.deactivate()
        for view, slot in self._clicks:
            view.scene().sigMouseClicked.disconnect(slot)
        self._clicks = []

    def set_tool(self, tool: str) -> None:
        """Make ``tool`` (one of :data:`TOOLS`) the active one."""
        if tool not in TOOLS:
            raise ValueError(f"unknown tool {tool!r}: one of {', '.join(TOOLS)}")
        self.tool = tool
        for space, lasso in self.lassos.items():
            lasso.closed = tool not in ("cut", "follow")
            lasso.set_active(tool in LINE_TOOLS and (tool not in SPATIAL_TOOLS
                                                     or space == "spatial"))
        # After the lasso: presses inside an obstacle reach the tool first.
        self.obstacles.set_active(tool == "obstacle")
        self.follow.set_active(tool == "follow")
        for layer in self.editor.layers.values():
            layer.set_interactive(tool in ("select", "pin"))
        self.drags.enabled = tool == "select"
        self.gizmo.set_enabled(tool == "select")
        self.tool_changed.emit(tool)

    def _blocked(self) -> bool:
        return self.editor.jobs.busy or self.drags.active

    def _line(self, space: str, line: np.ndarray) -> None:
        if self._blocked():
            return
        editor = self.editor
        if self.tool == "obstacle":
            self.obstacles.add(line)
            return
        if self.tool == "follow":
            self.follow.finish(line)
            return
        {"lasso": editor.lasso, "append": editor.append, "crop": editor.crop,
         "cut": editor.cut}[self.tool](space, line)

    def _click(self, space: str, view, ev) -> None:
        if ev.isAccepted() or ev.button() != _LEFT or self._blocked() \
                or self.tool not in ("select", "pin"):
            return
        box = view.getViewBox()
        if not box.sceneBoundingRect().contains(ev.scenePos()):
            return
        p = box.mapSceneToView(ev.scenePos())
        point = (p.x(), p.y())
        if self.tool == "select":
            self.editor.click(space, point, add=bool(ev.modifiers() & _SHIFT))
            return
        layer = self.editor.layers[space]
        cage_id = layer.cage_at(point)
        if cage_id is not None:
            layer.add_interior(cage_id, point)

    def _handle_clicked(self, cage_id: str, handle) -> None:
        if self.tool == "pin" and not self._blocked():
            self.editor.layers[self.editor.session.cage(cage_id).space].toggle_pin(cage_id, handle)
        elif self.tool == "select":
            self.editor.select([cage_id])
