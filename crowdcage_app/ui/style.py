"""One place for the editor's colours, pens, brushes and handle sizes.

Every view takes its look from here so that a cage, a selection or a problem looks
the same in the spatial view and in the time-track view.  The roles:

- paths / tracks: a muted steel blue, the quiet background of the picture;
- cages: a cycle of saturated colours (:func:`cage_color`), none of them red, orange
  (characters), magenta (selection) or the path blue;
- selection: magenta, which nothing else uses;
- faded: light grey, for things shown for context only;
- problem: red (over-stretched cage edges, collisions) -- red means "wrong" only;
- pinned handles: a black square with a white rim, larger than a normal handle;
- measurement (View > Analysis): the area dashed near-black, the line dashed deep
  blue (far more saturated than the paths), so neither reads as a cage or a selection;
- placing (paste, insert) and transforming a group: its paths, the transform gizmo and
  a selected obstacle in the selection's magenta.

Pens are cosmetic (width in pixels at any zoom).  Functions return fresh objects, so
callers may modify what they get.
"""

from __future__ import annotations

import pyqtgraph as pg
from PySide6 import QtCore, QtGui

BACKGROUND = "w"

# -- basic colours (RGB) ----------------------------------------------------------------
PATH_RGB = (70, 110, 160)          # same as spatial_view.PATH_PEN
TRACK_RGB = (95, 110, 130)
TRACK_DENSE_RGB = (170, 180, 195)  # tracks when rows are thinner than 3 px (a block)
TICK_RGB = (95, 110, 130)
SECOND_TICK_RGB = (30, 40, 55)
CHARACTER_RGB = (230, 120, 30)     # same as spatial_view.CHARACTER_BRUSH
SELECTION_RGB = (215, 25, 150)
FADED_RGB = (190, 195, 200)
PROBLEM_RGB = (225, 25, 25)
PINNED_RGB = (20, 20, 20)
HELD_RGB = (200, 30, 30)           # points the interactions cut by a cage hold in place
CURSOR_RGB = (230, 120, 30)
DROP_RGB = (30, 150, 90)
LABEL_RGB = (40, 40, 40)
MEASURE_AREA_RGB = (25, 25, 25)
MEASURE_LINE_RGB = (0, 70, 230)

# Cage colours, cycled by cage number.  Distinct from each other, from the roles
# above, and readable on white at 1-3 px.
CAGE_RGB = [
    (30, 150, 60),     # green (the paper's cage colour)
    (125, 60, 200),    # violet
    (185, 135, 0),     # gold
    (0, 135, 115),     # teal green
    (135, 85, 45),     # brown
    (105, 125, 0),     # olive
]

# -- sizes (pixels) -----------------------------------------------------------------------
HIT_RADIUS_PX = 8.0        # a handle is grabbable within this distance at any zoom
HANDLE_SIZE = 9
HANDLE_SIZE_SMALL = 6      # handles of a cage that is not selected
HANDLE_HOVER_SIZE = 13
PINNED_SIZE = 12
HELD_SIZE = 6
INTERIOR_SIZE = 14
TICK_MIN_SPACING_PX = 6.0  # frame ticks closer than this are thinned
TICK_MIN_ROW_PX = 6.0      # rows thinner than this get no ticks
LABEL_MIN_ROW_PX = 13.0    # rows at least this tall get name labels


def rgb(color: tuple[int, int, int], alpha: int = 255) -> QtGui.QColor:
    return QtGui.QColor(color[0], color[1], color[2], alpha)


def cage_rgb(index: int) -> tuple[int, int, int]:
    """RGB of cage number ``index`` (cycles through :data:`CAGE_RGB`)."""
    return CAGE_RGB[index % len(CAGE_RGB)]


def cage_color(index: int, alpha: int = 255) -> QtGui.QColor:
    return rgb(cage_rgb(index), alpha)


def pen(color: tuple[int, int, int] | QtGui.QColor, width: float = 1.0, alpha: int = 255,
        style: QtCore.Qt.PenStyle = QtCore.Qt.PenStyle.SolidLine) -> QtGui.QPen:
    """A cosmetic pen; ``color`` is an RGB tuple or a QColor."""
    c = QtGui.QColor(color) if isinstance(color, QtGui.QColor) else rgb(color, alpha)
    p = pg.mkPen(c, width=width, style=style)
    p.setCosmetic(True)
    return p


def brush(color: tuple[int, int, int] | QtGui.QColor, alpha: int = 255) -> QtGui.QBrush:
    c = QtGui.QColor(color) if isinstance(color, QtGui.QColor) else rgb(color, alpha)
    return pg.mkBrush(c)


# -- paths and tracks -------------------------------------------------------------------
def path_pen() -> QtGui.QPen:
    return pen(PATH_RGB, 1)


def track_pen(row_px: float = 10.0) -> QtGui.QPen:
    """Track lines for rows ``row_px`` pixels apart: bolder when tall, lighter when dense."""
    if row_px < 3.0:
        return pen(TRACK_DENSE_RGB, 1)
    return pen(TRACK_RGB, 2 if row_px >= 10.0 else 1)


def tick_pen() -> QtGui.QPen:
    return pen(TICK_RGB, 1, alpha=150)


def second_tick_pen() -> QtGui.QPen:
    """Ticks at every second of a track's own time: darker than frame ticks."""
    return pen(SECOND_TICK_RGB, 1.5, alpha=200)


def tempo_band_pen(color: tuple[int, int, int], width: float) -> QtGui.QPen:
    """A band over a run of frames whose tempo an edit changed (flat ends)."""
    p = pen(color, width, alpha=200)
    p.setCapStyle(QtCore.Qt.PenCapStyle.FlatCap)
    return p


def faded_pen(width: float = 1.0) -> QtGui.QPen:
    return pen(FADED_RGB, width)


def selection_pen(width: float = 2.0) -> QtGui.QPen:
    return pen(SELECTION_RGB, width)


def selection_brush(alpha: int = 255) -> QtGui.QBrush:
    return brush(SELECTION_RGB, alpha)


def problem_pen(width: float = 3.0) -> QtGui.QPen:
    return pen(PROBLEM_RGB, width)


def highlight_band_pen(color: tuple[int, int, int] | QtGui.QColor, width: float) -> QtGui.QPen:
    """Wide translucent band under the highlighted parts of tracks (flat caps)."""
    c = QtGui.QColor(color) if isinstance(color, QtGui.QColor) else rgb(color)
    c.setAlpha(150)
    p = pen(c, width)
    p.setCapStyle(QtCore.Qt.PenCapStyle.FlatCap)
    return p


# -- time cursor, row drag -------------------------------------------------------------------
def cursor_pen() -> QtGui.QPen:
    return pen(CURSOR_RGB, 2)


def cursor_hover_pen() -> QtGui.QPen:
    return pen(CURSOR_RGB, 4)


def drop_pen() -> QtGui.QPen:
    return pen(DROP_RGB, 2)


def drop_brush() -> QtGui.QBrush:
    return brush(DROP_RGB, 60)


def drag_source_brush() -> QtGui.QBrush:
    return brush(SELECTION_RGB, 45)


# -- lasso ------------------------------------------------------------------------------------
def lasso_pen() -> QtGui.QPen:
    return pen(SELECTION_RGB, 1.5, style=QtCore.Qt.PenStyle.DashLine)


def cut_pen() -> QtGui.QPen:
    return pen(PROBLEM_RGB, 1.5, style=QtCore.Qt.PenStyle.DashLine)


# -- placing and transforming groups (paste, insert, the transform gizmo) ---------------------
def ghost_pen() -> QtGui.QPen:
    """The paths of a group being placed or transformed, before the click commits it:
    the selection's magenta (the first cage's green would read as a cage)."""
    return pen(SELECTION_RGB, 1.5, alpha=200)


def gizmo_pen() -> QtGui.QPen:
    return pen(SELECTION_RGB, 1.5, style=QtCore.Qt.PenStyle.DashLine)


def gizmo_brush() -> QtGui.QBrush:
    return brush(SELECTION_RGB)


# -- obstacles --------------------------------------------------------------------------------
def obstacle_selected_pen() -> QtGui.QPen:
    return pen(SELECTION_RGB, 2.5)


# -- cages ----------------------------------------------------------------------------------------
def cage_boundary_pen(index: int, selected: bool) -> QtGui.QPen:
    return pen(cage_color(index), 2.5 if selected else 1.5)


def cage_wire_pen(index: int, selected: bool) -> QtGui.QPen:
    return pen(cage_color(index, 80 if selected else 40), 1)


def cage_fill_brush(index: int, selected: bool) -> QtGui.QBrush:
    return pg.mkBrush(cage_color(index, 45 if selected else 25))


def handle_pen(index: int) -> QtGui.QPen:
    return pen(cage_color(index), 1.5)


def handle_brush() -> QtGui.QBrush:
    return pg.mkBrush(255, 255, 255, 235)


def handle_hover_brush(index: int) -> QtGui.QBrush:
    return pg.mkBrush(cage_color(index))


def pinned_pen() -> QtGui.QPen:
    return pen((255, 255, 255), 1.5)


def pinned_brush() -> QtGui.QBrush:
    return brush(PINNED_RGB)


def interior_pen(index: int) -> QtGui.QPen:
    return pen(cage_color(index), 2.5)


def axis_text_pen() -> QtGui.QPen:
    return pen(LABEL_RGB, 1)


def measure_pen(color: tuple[int, int, int]) -> QtGui.QPen:
    """A dashed 2.5 px pen for the Analysis dock's area and line."""
    pen = pg.mkPen(color, width=2.5)
    pen.setStyle(QtCore.Qt.PenStyle.DashLine)
    return pen
