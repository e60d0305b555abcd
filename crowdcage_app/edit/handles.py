"""User handles on a spatial or temporal cage: parsing, their rows, and the checks
that refuse a handle before a gesture is set up (one line, the scene untouched)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ..geometry.mvc import mean_value_coordinates
from ..scene.limits import TIME_LIMIT
from ..scene.model import SceneError


class EditError(SceneError):
    """An edit cannot be carried out; the scene is unchanged."""


#: How a drag treats its handles.  ``landing`` (the default): handles and pins are hard,
#: point handles get local controls where something holds the crowd, and every frame
#: keeps the snapback's range, so the release keeps the preview.  ``paper``: section 5
#: as published, soft handles (weight ``wc``) over the boundary alone, frames
#: unbounded, and a release that snaps back with the dragged handle's weight reduced.
DRAG_MODELS = ("landing", "paper")


def check_model(model: str) -> str:
    """``model`` if it is one of :data:`DRAG_MODELS`, else an :class:`EditError`."""
    if model not in DRAG_MODELS:
        raise EditError(f"drag model must be one of {', '.join(DRAG_MODELS)}, got {model!r}")
    return model


@dataclass(frozen=True)
class Handle:
    """A user handle on a cage: a boundary ``vertex`` index or a ``point`` inside it.

    ``to`` is the target for a dragged handle and None for a pin (which holds the
    handle where it is now).
    """

    vertex: int | None = None
    point: tuple[float, float] | None = None
    to: tuple[float, float] | None = None

    @classmethod
    def parse(cls, spec: dict, dragged: bool) -> "Handle":
        """From the script form ``{"vertex": 3, "to": [x, y]}`` or ``{"point": [x, y], ...}``."""
        if not isinstance(spec, dict) or ("vertex" in spec) == ("point" in spec):
            raise EditError(f"a handle needs exactly one of 'vertex' or 'point', got {spec!r}")
        if dragged and "to" not in spec:
            raise EditError(f"a dragged handle needs a target 'to', got {spec!r}")
        to = _xy(spec["to"], "to") if dragged else None
        if "vertex" in spec:
            if not isinstance(spec["vertex"], int) or isinstance(spec["vertex"], bool):
                raise EditError(f"handle vertex must be an integer index, got {spec['vertex']!r}")
            return cls(vertex=spec["vertex"], to=to)
        return cls(point=_xy(spec["point"], "point"), to=to)


def handle_row(handle: Handle, boundary: np.ndarray, cage_id: str) -> np.ndarray:
    """The handle as a ``(1, m)`` row over a cage's boundary vertices ``(m, 2)``.

    A vertex is its unit row.  A point follows the cage as it is now: its mean value
    coordinates w.r.t. the current boundary map a new boundary to its new place.
    """
    m = len(boundary)
    if handle.vertex is not None:
        if not 0 <= handle.vertex < m:
            raise EditError(f"cage {cage_id!r} has vertices 0..{m - 1}, got vertex {handle.vertex}")
        row = np.zeros((1, m))
        row[0, handle.vertex] = 1.0
        return row
    return mean_value_coordinates(np.array([handle.point]), boundary)


def _xy(value, name: str) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.full(0, np.nan)
    if arr.shape != (2,) or not (np.abs(arr) <= TIME_LIMIT).all():
        raise EditError(f"handle {name!r} must be two numbers within +-{TIME_LIMIT:g} "
                        f"(metres, or seconds and rows), got {value!r}")
    return float(arr[0]), float(arr[1])


def check_apart(handles: list[Handle], boundary: np.ndarray, cage_id: str) -> None:
    """Refuse two handles or pins at one place (closer than 1e-3 of the cage): they
    would ask one point to be in two places, or hold it with no room to move."""
    where = np.array([boundary[h.vertex] if h.vertex is not None and 0 <= h.vertex < len(boundary)
                      else h.point if h.point is not None else (np.nan, np.nan)
                      for h in handles], dtype=np.float64).reshape(-1, 2)
    if len(where) < 2:
        return
    gap = np.hypot(*(where[:, None, :] - where[None, :, :]).transpose(2, 0, 1))
    gap[np.diag_indices(len(where))] = np.inf
    if np.nanmin(gap) < 1e-3 * float(np.ptp(boundary, axis=0).max()):
        a, _ = np.unravel_index(np.nanargmin(gap), gap.shape)
        x, y = where[a]
        raise EditError(f"cage {cage_id!r}: two handles or pins at ({x:g}, {y:g}); "
                        f"one place can be dragged or pinned, not both")


def check_inside(handles: list[Handle], kind: str, boundary: np.ndarray, cage_id: str) -> None:
    """Refuse a point handle or pin outside the cage as it is now (one line)."""
    points = [h.point for h in handles if h.point is not None]
    if not points:
        return
    polygon = shapely.Polygon(boundary)
    # Points on the boundary itself count as inside (a tolerance of 1e-9 of the cage).
    size = float(np.ptp(boundary, axis=0).max())
    inside = shapely.dwithin(polygon, shapely.points(np.array(points)), 1e-9 * size)
    for point, ok in zip(points, inside):
        if not ok:
            raise EditError(f"{kind} point ({point[0]:g}, {point[1]:g}) is outside cage "
                            f"{cage_id!r}; put it inside the cage or on its boundary")
