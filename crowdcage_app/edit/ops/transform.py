"""``transform``: a similarity transform (move, rotate, scale) of a spatial cage's points.

Enclosed points move by ``p' = about + scale R (p - about) + translate`` (about: by
default the centroid of the enclosed points), blended by the cage's padding where a path
leaves it, as a drag blends: characters wholly inside move exactly.  The cage's mesh
moves with them; its rest shape stays, so later drags and snapbacks still refer to it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...geometry.placement import RetimeError, blended, per_character, retimed, similarity
from ...scene.limits import COORDINATE_LIMIT, TIME_LIMIT
from ..commands import ChangeFrames
from ..handles import EditError
from ..registry import Field, MenuEntry, OpSpec, register
from .cages import CAGE
from .variation import JITTER, parse_jitter, retime_message

#: Largest scale factor (and 1 / smallest): a group is not blown up to a city.
SCALE = (0.01, 100.0)
ROTATE = (-3600.0, 3600.0)


def prepare_transform(session, cage_id, translate=(0.0, 0.0), rotate=0.0, scale=1.0,
                      about=None, jitter=None):
    """The transform of the ``transform`` op, computed and not applied (a ``Prepared``)."""
    from ..session import Prepared

    revision = session.scene.revision
    scene, cage = session.scene, session.cage(cage_id)
    if cage.space != "spatial":
        raise EditError(f"cage {cage_id!r} is temporal: transform moves points in space "
                        f"(retime moves them in time)")
    index = cage.point_indices
    before = scene.points[index]
    centre = before.mean(axis=0) if about is None else np.asarray(about, dtype=np.float64)
    moved = similarity(before, translate, rotate, scale, centre)
    values, label = {}, "transform"
    varied = parse_jitter(jitter, scene.n_characters)
    if varied is not None:
        offsets, angles, shifts = varied
        everywhere = scene.points.copy()
        everywhere[index] = moved
        moved = per_character(everywhere, scene.offsets, index, offsets, angles)
        if shifts.any():
            char = np.searchsorted(scene.offsets, index, side="right") - 1
            try:
                values["times"] = retimed(scene.times, scene.offsets, index, cage.padding,
                                          0.0, 1.0, extra=shifts[char])
            except RetimeError as exc:
                raise EditError(f"jitter: {retime_message(scene, exc)}") from None
            if not (np.abs(values["times"]) <= TIME_LIMIT).all():
                raise EditError(f"transform: the jittered times would leave +-{TIME_LIMIT:g} s")
    points = blended(before, moved, cage.padding)
    if not (np.abs(points) <= COORDINATE_LIMIT).all():
        raise EditError(f"transform: the points would leave +-{COORDINATE_LIMIT:g} m")
    values["points"] = points
    mesh = similarity(cage.current_vertices, translate, rotate, scale, centre)
    after = [dataclasses.replace(c, deformed=mesh) if c.id == cage_id else c
             for c in scene.cages]
    return Prepared(ChangeFrames(label, index, values, (scene.cages, after)), None, revision)


register(OpSpec(
    "transform",
    (CAGE, Field("translate", "point", default=(0.0, 0.0), range=(0.0, COORDINATE_LIMIT),
                 doc="metres"),
     Field("rotate", "number", default=0.0, range=ROTATE, doc="degrees, counter-clockwise"),
     Field("scale", "number", default=1.0, range=SCALE),
     Field("about", "point", range=(0.0, COORDINATE_LIMIT),
           doc="metres; default the centroid of the enclosed points"),
     JITTER),
    "moves, rotates and scales the cage's points (padding-blended where paths leave it)",
    prepare=prepare_transform, job=False,
    menus=(MenuEntry("transform", "Trans&form...", "&Cage", ("Ctrl+T",),
                     "Move, rotate and scale the selected cage's characters by exact numbers",
                     selection="cage", ask=("translate", "rotate", "scale")),)))
