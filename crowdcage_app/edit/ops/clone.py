"""``copy``, ``paste`` and ``duplicate``: the enclosed parts of a cage's paths as new
characters, moved rigidly and shifted in time, with a new spatial cage around them.

The copied characters keep their interactions among themselves, their clips and their
phases at the first copied frame (:func:`crowdcage_app.scene.compose.extract`).  They
get fresh ids and names (``<name> copy``, ``<name> copy 2``...) and turn about the
copied cage's centroid.  Paste and duplicate are one undo step each; copy changes
nothing in the scene and is no step.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ...geometry.cage_build import make_cage
from ...geometry.placement import per_character
from ...scene.compose import append_scene, extract, placed
from ...scene.limits import COORDINATE_LIMIT, TIME_LIMIT
from ...scene.model import Scene
from ..commands import ReplaceCharacters
from ..handles import EditError
from ..registry import Field, MenuEntry, OpSpec, register
from .cages import CAGE
from .transform import ROTATE
from .variation import JITTER, parse_jitter

TRANSLATE = Field("translate", "point", default=(0.0, 0.0), range=(0.0, COORDINATE_LIMIT),
                  doc="metres")
ROTATION = Field("rotate", "number", default=0.0, range=ROTATE,
                 doc="degrees, counter-clockwise about the group's centroid")
TIME_OFFSET = Field("time_offset", "number", default=0.0, range=(-TIME_LIMIT, TIME_LIMIT),
                    doc="seconds")
NEW_CAGE = Field("id", "new_id", keyword="cage_id", doc="the new cage's id")
PLACEMENT = (TRANSLATE, ROTATION, TIME_OFFSET, NEW_CAGE, JITTER)
#: Duplicate's source cage: its own keyword, as ``id`` (the new cage) takes ``cage_id``.
SOURCE = dataclasses.replace(CAGE, keyword="source")


def copied(session, cage_id: str) -> tuple[Scene, np.ndarray]:
    """The enclosed parts of a cage's paths as characters, and their centroid ``(2,)``."""
    from ...motion.gait import LoopedClip

    scene, cage = session.scene, session.cage(cage_id)
    index = cage.point_indices
    # Only the clips the part uses need their loop (its speed moves a phase to a frame).
    used = np.unique(scene.clip_index[np.unique(
        np.searchsorted(scene.offsets, index, side="right") - 1)])
    speeds = np.full(len(scene.clips), np.nan)
    for k in used[used >= 0]:
        speeds[k] = LoopedClip.build(scene.clips[k]).speed
    part, _ = extract(scene, index, clip_speeds=speeds)
    return part, scene.points[index].mean(axis=0)


def prepare_adding(session, group: Scene, about: np.ndarray, label: str, translate=(0.0, 0.0),
                   rotate=0.0, time_offset=0.0, cage_id=None, jitter=None):
    """``group``'s characters placed (turned about ``about``) and added to the scene with
    a new spatial cage around them: the ``Prepared`` of paste, duplicate and insert."""
    from ..session import Prepared

    revision = session.scene.revision
    cage_id = session.check_new_id(cage_id)
    if group.n_characters == 0:
        raise EditError(f"{label}: there are no characters to add")
    moved = placed(group, translate, rotate, about, time_offset)
    varied = parse_jitter(jitter, moved.n_characters)
    if varied is not None:
        offsets, angles, shifts = varied
        moved.points = per_character(moved.points, moved.offsets, np.arange(moved.n_points),
                                     offsets, angles)
        moved.times = moved.times + np.repeat(shifts, np.diff(moved.offsets))
        # placed() checked the limits before the jitter; the jitter may cross them.
        if not (np.abs(moved.points) <= COORDINATE_LIMIT).all():
            raise EditError(f"{label}: the jittered points would leave +-{COORDINATE_LIMIT:g} m")
        if not (np.abs(moved.times) <= TIME_LIMIT).all():
            raise EditError(f"{label}: the jittered times would leave +-{TIME_LIMIT:g} s")
    scene = session.scene
    joined, rows = append_scene(scene, moved)
    params = session.params.cage_params("spatial")
    cage = make_cage(cage_id, "spatial", joined.points, np.arange(rows.start, rows.stop),
                     offsets=joined.offsets, boundary_interactions=session.params.boundary_interactions,
                     **params)
    joined.cages = list(joined.cages) + [cage]
    return Prepared(ReplaceCharacters(label, scene, joined), cage_id, revision)


def apply_copy(session, cage_id):
    """Keep the cage's characters for a paste; the scene does not change."""
    session.clipboard = copied(session, cage_id)
    return {"characters": session.clipboard[0].n_characters}


def prepare_paste(session, **placement):
    if session.clipboard is None:
        raise EditError("paste: nothing copied yet (copy a cage first)")
    group, about = session.clipboard
    return prepare_adding(session, group, about, "paste", **placement)


def prepare_duplicate(session, source, **placement):
    group, about = copied(session, source)
    return prepare_adding(session, group, about, "duplicate", **placement)


register(OpSpec(
    "copy", (CAGE,), "keeps the cage's characters (the enclosed parts of their paths) for a paste",
    apply=apply_copy, job=False,
    menus=(MenuEntry("copy", "&Copy", "&Edit", ("Ctrl+C",),
                     "Copy the selected cage's characters (the parts of their paths inside it)",
                     selection="cage"),)))
register(OpSpec(
    "paste", PLACEMENT, "the copied characters, moved and shifted, as new characters in a new "
    "cage", prepare=prepare_paste, selects=lambda new: [new]))
register(OpSpec(
    "duplicate", (SOURCE, *PLACEMENT), "copy and paste in one step",
    prepare=prepare_duplicate, selects=lambda new: [new]))
