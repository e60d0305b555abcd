"""A scene as PedPy trajectory data: paths on one frame grid, and the walkable area.

PedPy needs one frame rate and integer frames, while a scene's characters may have
different rates and edited (non-uniform) times.  :func:`resample` samples every path
at the scene's highest rate on one grid, frame ``k`` at reference time
``t0 + k / fps`` with ``t0`` the scene's earliest time, by linear interpolation
between the path's own points, and only within each character's own time span: no
extrapolation, so a character is in the data from the first grid frame at or after
its first point to the last one at or before its last point.  A character whose
span holds no grid frame is left out (and counted).

:func:`walkable_area` builds the area PedPy clips Voronoi cells to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pedpy
import shapely

from ..scene.limits import InputError
from ..scene.model import Scene, SceneError
from ..scene.obstacle_io import polygon_from_wkt

#: Grid frames this close (in frames) to a character's first or last time count as
#: inside its span: stored times carry rounding (1/30 s is not a binary fraction).
FRAME_TOLERANCE = 1e-6
#: Margin around the paths where there is no walkable outline (metres): the cells of
#: the outermost pedestrians reach half a metre beyond them.
MARGIN = 0.5


@dataclass(frozen=True)
class Samples:
    """A scene's paths resampled on one frame grid.

    Attributes
    ----------
    fps : float
        The grid's rate, the scene's highest ``fps``.
    t0 : float
        Reference time of frame 0, the scene's earliest time (s).
    character : (S,) int64
        Row of the sampled character in the scene, ascending.
    frame : (S,) int64
        Grid frame of each sample, ascending within a character.
    points : (S, 2) float64
        Interpolated positions in metres.
    dropped : int
        Characters whose time span holds no grid frame.
    """

    fps: float
    t0: float
    character: np.ndarray
    frame: np.ndarray
    points: np.ndarray
    dropped: int

    def time(self, frames: np.ndarray) -> np.ndarray:
        """Reference time of grid ``frames`` in seconds, same shape."""
        return self.t0 + frames / self.fps


def resample(scene: Scene) -> Samples:
    """Every character's path at the scene's highest rate on one grid (module docstring).

    Raises
    ------
    SceneError
        The scene has no path points.
    """
    if scene.n_points == 0:
        raise SceneError("the scene has no path points to analyse")
    fps, t0 = float(scene.fps.max()), float(scene.times.min())
    start, end = scene.offsets[:-1], scene.offsets[1:] - 1
    first = np.ceil((scene.times[start] - t0) * fps - FRAME_TOLERANCE).astype(np.int64)
    last = np.floor((scene.times[end] - t0) * fps + FRAME_TOLERANCE).astype(np.int64)
    count = np.maximum(last - first + 1, 0)
    character = np.repeat(np.arange(scene.n_characters, dtype=np.int64), count)
    rank = np.arange(len(character)) - np.repeat(np.cumsum(count) - count, count)
    frame = first[character] + rank
    # Clamp: the tolerance may put the first or last grid time a hair outside the span.
    t = np.clip(t0 + frame / fps, scene.times[start][character], scene.times[end][character])
    points = _interpolate(scene, character, t)
    return Samples(fps=fps, t0=t0, character=character, frame=frame, points=points,
                   dropped=int(np.count_nonzero(count == 0)))


def _interpolate(scene: Scene, character: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Positions of ``character`` at times ``t`` within their spans, ``(S, 2)`` float64.

    One binary search finds every sample's segment: on keys that put each character's
    times in its own band, ``(time - t0) + character * span``.
    """
    times, t0 = scene.times, float(scene.times.min())
    span = float(times.max()) - t0 + 1.0
    keys = (times - t0) + scene.point_character() * span
    k = np.searchsorted(keys, (t - t0) + character * span, side="right") - 1
    start, end = scene.offsets[character], scene.offsets[character + 1] - 1
    k = np.clip(k, start, np.maximum(end - 1, start))
    k1 = np.minimum(k + 1, end)
    # Weights from the times themselves: the keys' rounding only picks the segment.
    dt = times[k1] - times[k]
    w = np.where(dt > 0, np.clip((t - times[k]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0), 0.0)
    p0 = scene.points[k]
    return p0 + w[:, None] * (scene.points[k1] - p0)


def trajectory_data(scene: Scene, samples: Samples) -> pedpy.TrajectoryData:
    """The samples as PedPy trajectory data: ``id`` is the character's id."""
    frame = pd.DataFrame({"id": scene.ids[samples.character], "frame": samples.frame,
                          "x": samples.points[:, 0], "y": samples.points[:, 1]})
    return pedpy.TrajectoryData(data=frame, frame_rate=samples.fps)


def walkable_area(scene: Scene, points: np.ndarray) -> tuple[pedpy.WalkableArea, list[str]]:
    """The area PedPy clips the Voronoi cells to, and notes on what it left out.

    The outline is the walkable area a JuPedSim import keeps in ``metadata``
    (``walkable``, WKT) when it covers every sampled position, otherwise the box
    around the positions grown by :data:`MARGIN`.  The scene's obstacles are cut
    out of it, but for those that a sample lies in (a path edited or simulated into
    an obstacle), as PedPy needs every pedestrian inside the walkable area.

    Parameters
    ----------
    points : (S, 2) float64
        The sampled positions (:attr:`Samples.points`).

    Raises
    ------
    SceneError
        What is left falls apart into several pieces with pedestrians in them.
    """
    outline, notes = _outline(scene, points)
    holes, entered = [], 0
    for o in range(len(scene.obstacles)):
        obstacle = shapely.make_valid(shapely.Polygon(scene.obstacles.polygon(o)))
        if _holds_any(obstacle, points):
            entered += 1
        else:
            holes.append(obstacle)
    if entered:
        notes.append(f"{entered} of {len(scene.obstacles)} obstacles have paths inside them: "
                     f"the Voronoi cells ignore those")
    area = shapely.difference(outline, shapely.union_all(holes)) if holes else outline
    parts = [p for p in shapely.get_parts(area) if _holds_any(p, points)]
    if len(parts) != 1:
        raise SceneError(f"the walkable area falls apart into {len(parts)} pieces with "
                         f"pedestrians in each (obstacles cut it); PedPy's Voronoi cells "
                         f"need one piece: analyse with --no-voronoi")
    return pedpy.WalkableArea(parts[0]), notes


def _outline(scene: Scene, points: np.ndarray) -> tuple[shapely.Geometry, list[str]]:
    box = shapely.box(*points.min(axis=0), *points.max(axis=0))
    box = box.buffer(MARGIN, join_style="mitre")
    wkt = scene.metadata.get("walkable")
    if not wkt:
        return box, []
    try:
        walkable = polygon_from_wkt(wkt, "the walkable area in the metadata")
    except InputError as exc:
        return box, [f"{exc}: the Voronoi cells use the box around the paths"]
    shapely.prepare(walkable)
    outside = np.count_nonzero(~shapely.intersects_xy(walkable, points[:, 0], points[:, 1]))
    if outside:
        return box, [f"{outside} sampled positions lie outside the walkable area in the "
                     f"metadata: the Voronoi cells use the box around the paths"]
    return walkable, []


def _holds_any(polygon: shapely.Geometry, points: np.ndarray) -> bool:
    """Whether a point of ``points`` lies in or on ``polygon`` (box test first: fast)."""
    x0, y0, x1, y1 = polygon.bounds
    shapely.prepare(polygon)
    near = points[(points[:, 0] >= x0) & (points[:, 0] <= x1)
                  & (points[:, 1] >= y0) & (points[:, 1] <= y1)]
    return bool(len(near)) and bool(shapely.intersects_xy(polygon, near[:, 0], near[:, 1]).any())
