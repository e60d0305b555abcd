"""The one registry of the editor's actions: menus, the toolbar and shortcuts come from it.

The edit operations' entries (text, keys, tip) come from the op registry
(:mod:`crowdcage_app.edit.registry`, :func:`op_action`); this list only places them.
Each :class:`ActionSpec` names a handler; :class:`Actions` makes one ``QAction`` per
spec, connects it, and builds the menu bar and the toolbar from the same list, so a
shortcut or a tooltip is written once.  Actions in a ``group`` are checkable and
exclusive (the tools).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from PySide6 import QtGui, QtWidgets

from ..edit.registry import menu_entry

_Std = QtGui.QKeySequence.StandardKey


@dataclass(frozen=True)
class ActionSpec:
    """One action: where it shows, its key and what it does.

    Attributes
    ----------
    name : str
        Key of the handler and of :class:`Actions`.
    text : str
        Menu text (``&`` marks the mnemonic).
    menu : str
        Top-level menu; ``submenu`` nests it one level further.
    keys : tuple
        Shortcuts: strings (``"Ctrl+Shift+Z"``) or standard keys.
    tip : str
        Tooltip and status tip.
    group : str, optional
        Exclusive checkable group (tools).
    checkable : bool
    toolbar : bool
        Shown on the toolbar too.
    separator : bool
        A separator goes before it (menu and toolbar).
    """

    name: str
    text: str
    menu: str
    keys: tuple = ()
    tip: str = ""
    group: str | None = None
    checkable: bool = False
    toolbar: bool = False
    separator: bool = False
    submenu: str | None = None


def op_action(name: str, separator: bool = False) -> ActionSpec:
    """The action of the op registry's menu entry ``name`` (its handler runs the op)."""
    _, entry = menu_entry(name)
    return ActionSpec(entry.name, entry.text, entry.menu, entry.keys, entry.tip,
                      toolbar=entry.toolbar, separator=separator, submenu=entry.submenu)


def op_actions() -> tuple[str, ...]:
    """Names of the actions that run an op registry's menu entry."""
    return tuple(spec.name for spec in ACTIONS if _is_op(spec.name))


def _is_op(name: str) -> bool:
    try:
        menu_entry(name)
    except KeyError:
        return False
    return True


MENUS = ("&File", "&Edit", "&Tools", "&Cage", "T&racks", "&View")

ACTIONS: tuple[ActionSpec, ...] = (
    ActionSpec("new", "&New", "&File", (_Std.New,), "Start an empty scene"),
    ActionSpec("new_simulation", "New from Si&mulation...", "&File", ("Ctrl+Shift+N",),
               "Simulate a crowd with JuPedSim from a scenario (walkable area, groups, exits)"),
    ActionSpec("open", "&Open...", "&File", (_Std.Open,), "Open a .crowd scene"),
    ActionSpec("save", "&Save", "&File", (_Std.Save,), "Save the scene"),
    ActionSpec("save_as", "Save &As...", "&File", ("Ctrl+Shift+S",), "Save under a new name"),
    ActionSpec("import", "&Import Trajectories...", "&File", ("Ctrl+I",),
               "Read pedestrian trajectories (obsmat, trajnet, hermes, csv, JuPedSim, USD)",
               separator=True),
    ActionSpec("insert", "Insert C&rowd...", "&File", ("Ctrl+Shift+I",),
               "Bring the characters of a .crowd or trajectory file into this scene; they "
               "follow the mouse until a click places them (R turns them)"),
    ActionSpec("import_obstacles", "Import &Obstacles...", "&File", (),
               "Add the polygons of a WKT or GeoJSON file as obstacles (a walkable area: its "
               "holes, and its outline as walls)"),
    ActionSpec("attach_clip", "Attach &Clip...", "&File", (),
               "Give a BVH walk to the selected characters (all if none is selected)"),
    ActionSpec("export_csv", "&CSV...", "&File", ("Ctrl+E",),
               "Write the paths as character,frame,time,x,y", submenu="&Export"),
    ActionSpec("export_bvh", "&BVH...", "&File", (),
               "Write each character's full-body motion as a BVH file into a folder",
               submenu="&Export"),
    ActionSpec("export_usd", "&USD...", "&File", (),
               "Write the crowd's full-body motion as a USD stage", submenu="&Export"),
    ActionSpec("quit", "&Quit", "&File", (_Std.Quit,), "Close the editor", separator=True),
    ActionSpec("undo", "&Undo", "&Edit", ("Ctrl+Z",), "Undo the last edit", toolbar=True),
    ActionSpec("redo", "&Redo", "&Edit", ("Ctrl+Shift+Z", "Ctrl+Y"), "Redo the undone edit",
               toolbar=True),
    op_action("copy", separator=True),
    ActionSpec("paste", "&Paste", "&Edit", ("Ctrl+V",),
               "Place the copied characters: they follow the mouse, R turns them, a click "
               "drops them, Esc cancels"),
    ActionSpec("duplicate", "D&uplicate", "&Edit", ("Ctrl+D",),
               "Copy the selected cage's characters beside them, in a new cage"),
    ActionSpec("tool_select", "&Select / Drag", "&Tools", ("V",),
               "Click to select a cage or a path (Shift adds); drag cage handles",
               group="tool", toolbar=True, separator=True),
    ActionSpec("tool_lasso", "&Lasso", "&Tools", ("L",),
               "Draw around paths to cage them (in the track view: a temporal cage)",
               group="tool", toolbar=True),
    ActionSpec("tool_append", "&Append", "&Tools", ("Shift+L",),
               "Lasso more points into the selected cage", group="tool", toolbar=True),
    ActionSpec("tool_crop", "C&rop", "&Tools", ("X",),
               "Lasso the points of the selected cage to keep", group="tool", toolbar=True),
    ActionSpec("tool_cut", "&Cut", "&Tools", ("C",), "Draw a line across a cage to cut it in two",
               group="tool", toolbar=True),
    ActionSpec("tool_pin", "&Pin", "&Tools", ("P",),
               "Click a handle to pin or unpin it; click inside a cage to add a point handle",
               group="tool", toolbar=True),
    ActionSpec("tool_obstacle", "&Obstacle", "&Tools", ("O",),
               "Draw an obstacle; click one to select it, drag it to move it, Delete removes it",
               group="tool", toolbar=True),
    ActionSpec("tool_follow", "&Follow a Path", "&Tools", ("W",),
               "The selected group walks along a curve: Shift+draw where it goes; or draw the "
               "curve it follows now, then where it goes", group="tool", toolbar=True),
    op_action("merge", separator=True), op_action("convert"), op_action("delete"),
    op_action("transform", separator=True), op_action("retime"), op_action("delete_characters"),
    op_action("stitch"),
    ActionSpec("interactions_keep", "&Keep (Pin the Inside Side)", "&Cage", (),
               "Drags of the selected cage (of new cages if none is selected) keep "
               "interactions its boundary cuts by pinning their inside side (the paper)",
               group="boundary_interactions", submenu="&Boundary Interactions"),
    ActionSpec("interactions_relax", "&Relax", "&Cage", (),
               "Drags of the selected cage (of new cages if none is selected) leave out "
               "interactions its boundary cuts and those in its padding; they stay in the scene",
               group="boundary_interactions", submenu="&Boundary Interactions"),
    ActionSpec("interactions_carry", "&Carry the Partners", "&Cage", (),
               "Take the outside partners' interacting frames into the selected cage (new "
               "cages if none is selected), so that groups move together",
               group="boundary_interactions", submenu="&Boundary Interactions"),
    op_action("resolve", separator=True), op_action("overlap_keep"), op_action("overlap_merge"),
    ActionSpec("auto_resolve", "Resolve Collisions After Each &Release", "&Cage", (),
               "Run Resolve Collisions each time a dragged cage is released (its own "
               "undo step)", checkable=True),
    op_action("sort_id"), op_action("sort_x"), op_action("sort_y"),
    ActionSpec("sort_axis", "along an &Axis...", "T&racks", (),
               "Sort by the position along a direction you give", submenu="&Sort Tracks"),
    ActionSpec("sort_timing", "by &Timing", "T&racks", (),
               "Sort by when each character enters the selected cage", submenu="&Sort Tracks"),
    ActionSpec("play", "&Play / Pause", "&View", ("Space",), "Play the crowd", checkable=True,
               toolbar=True, separator=True),
    ActionSpec("step_back", "Step &Back", "&View", ("Left",), "One frame back"),
    ActionSpec("step_forward", "Step &Forward", "&View", ("Right",), "One frame on"),
    ActionSpec("fit", "&Fit", "&View", ("F",), "Frame the whole scene in both views",
               toolbar=True, separator=True),
    ActionSpec("quality", "Show &Stretch", "&View", ("S",),
               "Colour cage edges stretched outside the snapback range red", checkable=True),
    ActionSpec("links", "Show &Interactions", "&View", ("I",),
               "Thin lines between interacting characters", checkable=True),
    ActionSpec("tempo", "Show T&empo", "&View", ("E",),
               "Colour the time tracks where an edit made a walker faster (red) or slower "
               "(blue) than recorded", checkable=True),
    ActionSpec("analysis", "&Analysis", "&View", ("Shift+A",),
               "Density, speed and flow through PedPy in a dock, with the measurement area "
               "and line drawn in the spatial view (drag their corners)", checkable=True),
    ActionSpec("skeletons", "Show S&keletons", "&View", ("K",),
               "Draw the characters with clips as skeletons at the current time",
               checkable=True),
    ActionSpec("view_3d", "&3D Skeleton View", "&View", ("Shift+K",),
               "Show the skeletons in a 3D view (needs OpenGL)", checkable=True),
)


class Actions:
    """The ``QAction`` of every :data:`ACTIONS` entry, connected to ``handlers[name]``.

    Checkable actions call their handler with the new state; the others with nothing.
    """

    def __init__(self, window: QtWidgets.QMainWindow, handlers: Mapping[str, Callable]) -> None:
        self.window = window
        self.actions: dict[str, QtGui.QAction] = {}
        self.groups: dict[str, QtGui.QActionGroup] = {}
        missing = [s.name for s in ACTIONS if s.name not in handlers]
        if missing:
            raise ValueError(f"no handler for action {missing[0]!r}")
        for spec in ACTIONS:
            action = QtGui.QAction(spec.text, window)
            action.setShortcuts([QtGui.QKeySequence(k) for k in spec.keys])
            keys = ", ".join(QtGui.QKeySequence(k).toString() for k in spec.keys)
            action.setToolTip(f"{spec.tip} ({keys})" if keys else spec.tip)
            action.setStatusTip(spec.tip)
            handler = handlers[spec.name]
            if spec.group is not None:
                group = self.groups.get(spec.group)
                if group is None:
                    group = self.groups[spec.group] = QtGui.QActionGroup(window)
                    group.setExclusive(True)
                action.setCheckable(True)
                group.addAction(action)
                action.triggered.connect(lambda checked=False, h=handler: h())
            elif spec.checkable:
                action.setCheckable(True)
                action.toggled.connect(handler)
            else:
                action.triggered.connect(lambda checked=False, h=handler: h())
            window.addAction(action)    # shortcuts work wherever the focus is
            self.actions[spec.name] = action

    def __getitem__(self, name: str) -> QtGui.QAction:
        return self.actions[name]

    def build_menus(self, bar: QtWidgets.QMenuBar) -> dict[str, QtWidgets.QMenu]:
        """Fill the menu bar; returns the menus and submenus by title."""
        menus: dict[str, QtWidgets.QMenu] = {title: bar.addMenu(title) for title in MENUS}
        for spec in ACTIONS:
            menu = menus[spec.menu]
            if spec.submenu is not None:
                if spec.submenu not in menus:
                    menus[spec.submenu] = menu.addMenu(spec.submenu)
                menu = menus[spec.submenu]
            if spec.separator:
                menu.addSeparator()
            menu.addAction(self.actions[spec.name])
        return menus

    def build_toolbar(self, toolbar: QtWidgets.QToolBar) -> None:
        for spec in ACTIONS:
            if spec.toolbar:
                if spec.separator:
                    toolbar.addSeparator()
                toolbar.addAction(self.actions[spec.name])
