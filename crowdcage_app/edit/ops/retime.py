"""``retime``: shift and speed up or slow down the enclosed frames of a cage in time.

Enclosed frames get ``t' = t0 + (t - t0) / speed + shift`` (``t0``: the cage's earliest
enclosed time), blended by the cage's padding where a track leaves it; characters wholly
inside shift and scale exactly.  Time must increase on every track afterwards, or the op
is refused naming the track.  A temporal cage's mesh moves along the time axis with its
frames; a spatial cage is unchanged (its points do not move in space).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...geometry.placement import SHIFT_MAX, SPEED, RetimeError, retimed
from ...scene.limits import TIME_LIMIT
from ..commands import ChangeFrames
from ..handles import EditError
from ..registry import Field, MenuEntry, OpSpec, register
from .cages import CAGE
from .variation import JITTER, parse_jitter, retime_message


def prepare_retime(session, cage_id, shift=0.0, speed=1.0, jitter=None):
    """The ``retime`` op computed and not applied (a ``Prepared``)."""
    from ..session import Prepared

    revision = session.scene.revision
    scene, cage = session.scene, session.cage(cage_id)
    index = cage.point_indices
    extra = None
    varied = parse_jitter(jitter, scene.n_characters)
    if varied is not None:
        extra = varied[2][np.searchsorted(scene.offsets, index, side="right") - 1]
    t0 = float(scene.times[index].min())
    try:
        times = retimed(scene.times, scene.offsets, index, cage.padding, shift, speed, t0, extra)
    except RetimeError as exc:
        raise EditError(f"retime: {retime_message(scene, exc)}; try a smaller change or a "
                        f"deeper padding") from None
    if not (np.abs(times) <= TIME_LIMIT).all():
        raise EditError(f"retime: the times would leave +-{TIME_LIMIT:g} s")
    after = scene.cages
    if cage.space == "temporal":
        # The mesh lives in (time, row): its time axis takes the same map as the frames.
        mesh = cage.current_vertices.copy()
        mesh[:, 0] = t0 + (mesh[:, 0] - t0) / speed + shift
        after = [dataclasses.replace(c, deformed=mesh) if c.id == cage_id else c
                 for c in scene.cages]
    return Prepared(ChangeFrames("retime", index, {"times": times}, (scene.cages, after)),
                    None, revision)


register(OpSpec(
    "retime",
    (CAGE, Field("shift", "number", default=0.0, range=(-SHIFT_MAX, SHIFT_MAX), doc="seconds"),
     Field("speed", "number", default=1.0, range=SPEED, doc="2 plays the cage twice as fast"),
     JITTER),
    "shifts the cage's frames in time and changes their speed (padding-blended)",
    prepare=prepare_retime, job=False,
    menus=(MenuEntry("retime", "Reti&me...", "&Cage", ("Ctrl+R",),
                     "Shift the selected cage's frames in time and change their speed",
                     selection="cage", ask=("shift", "speed")),)))
