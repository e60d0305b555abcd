"""The environment: add, delete, move and import obstacle polygons.

Collision avoidance and the spatial view read ``scene.obstacles``, so a change is used
at once.  Polygons are checked by :func:`crowdcage_app.scene.obstacle_io.check_polygon`
(at least 3 vertices, finite, not self-intersecting, some area).
"""

from __future__ import annotations

from ...scene.limits import COORDINATE_LIMIT
from ...scene.obstacle_io import (moved_polygon, read_obstacles, replaced_polygon, with_polygon,
                                  without_polygon)
from ...scene.model import Obstacles
from ..commands import ReplaceObstacles
from ..registry import Field, OpSpec, register
from .transform import ROTATE

INDEX = Field("index", "integer", required=True, range=(0, 10**9), doc="0 is the first obstacle")


def _prepared(session, label: str, after: Obstacles):
    from ..session import Prepared

    scene = session.scene
    return Prepared(ReplaceObstacles(label, scene.obstacles, after), len(after) - 1,
                    scene.revision, ends_drag=False)


def prepare_add(session, polygon):
    """``add_obstacle``: the new obstacle's index is the result."""
    return _prepared(session, "add obstacle", with_polygon(session.scene.obstacles, polygon))


def prepare_delete(session, index):
    return _prepared(session, "delete obstacle", without_polygon(session.scene.obstacles, index))


def prepare_move(session, index, translate=(0.0, 0.0), rotate=0.0):
    obstacles = session.scene.obstacles
    # An index out of range is refused in one line before the polygon is read (numpy's
    # IndexError would say nothing of the obstacles).
    without_polygon(obstacles, index)
    moved = moved_polygon(obstacles.polygon(index), translate, rotate)
    return _prepared(session, "move obstacle", replaced_polygon(obstacles, index, moved))


def prepare_import(session, path):
    """``import_obstacles``: every polygon of a WKT or GeoJSON file added."""
    polygons = read_obstacles(path)
    obstacles = session.scene.obstacles
    after = Obstacles.from_polygons([obstacles.polygon(o) for o in range(len(obstacles))]
                                    + polygons)
    return _prepared(session, "import obstacles", after)


register(OpSpec(
    "add_obstacle", (Field("polygon", "points", required=True, range=(0.0, COORDINATE_LIMIT)),),
    "adds an obstacle polygon (metres); the result is its index",
    prepare=prepare_add, job=False))
register(OpSpec("delete_obstacle", (INDEX,), "removes obstacle `index`", prepare=prepare_delete,
                job=False))
register(OpSpec(
    "move_obstacle",
    (INDEX, Field("translate", "point", default=(0.0, 0.0), range=(0.0, COORDINATE_LIMIT)),
     Field("rotate", "number", default=0.0, range=ROTATE, doc="degrees about its centroid")),
    "moves and turns obstacle `index`", prepare=prepare_move, job=False))
register(OpSpec(
    "import_obstacles", (Field("file", "path", required=True, keyword="path"),),
    "adds the polygons of a WKT or GeoJSON file (a walkable area's holes become obstacles, "
    "its outline walls)", prepare=prepare_import))
