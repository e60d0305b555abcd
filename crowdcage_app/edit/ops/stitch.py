"""``stitch``: join characters whose paths end in cage ``from`` to characters whose paths
start in cage ``to`` (a minimum-cost pairing on distance and heading), the gap filled by
a C1 segment (:mod:`crowdcage_app.scene.stitch`).  Each joined pair becomes one
character keeping the first one's id; cages holding joined characters' frames are made
anew around them (the joins changed where their paths end)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ...scene.stitch import BLEND_RANGE, pair_ends, path_ends, stitch
from ..commands import ReplaceCharacters
from ..handles import EditError
from ..registry import Field, MenuEntry, OpSpec, register


def _ends_in(scene, cage, last: bool) -> np.ndarray:
    """Characters whose last (first) frame lies in ``cage``: ``(k,)`` int64."""
    frames = scene.offsets[1:] - 1 if last else scene.offsets[:-1]
    return np.flatnonzero(np.isin(frames, cage.point_indices))


def prepare_stitch(session, from_cage, to_cage, blend=1.0):
    from ..session import Prepared

    scene = session.scene
    first, second = session.cage(from_cage), session.cage(to_cage)
    if from_cage == to_cage:
        raise EditError("stitch: 'from' and 'to' must be two different cages")
    ending = _ends_in(scene, first, last=True)
    starting = np.setdiff1d(_ends_in(scene, second, last=False), ending)
    for what, cage_id, found in (("ends", from_cage, ending), ("starts", to_cage, starting)):
        if not len(found):
            raise EditError(f"stitch: no character's path {what} in cage {cage_id!r}")
    _, _, end_points, end_velocity = path_ends(scene, ending)
    start_points, start_velocity, _, _ = path_ends(scene, starting)
    pairs = pair_ends(end_points, end_velocity, start_points, start_velocity)
    pairs = np.c_[ending[pairs[:, 0]], starting[pairs[:, 1]]]
    joined, report = stitch(scene, pairs, blend)
    old_to_new = report.pop("old_to_new")
    touched = np.zeros(scene.n_points, dtype=bool)
    for c in pairs.ravel():
        touched[scene.frames(int(c))] = True
    cages = []
    for cage in scene.cages:
        index = old_to_new[cage.point_indices]
        if cage.space == "spatial" and not touched[cage.point_indices].any():
            cages.append(dataclasses.replace(cage, point_indices=index))
        else:        # padding runs or track rows changed
            rows = joined.track_rows.astype(np.float64) if cage.space == "temporal" else None
            cages.append(session.rebuilt(cage, np.sort(index), joined.points, joined.times,
                                         rows=rows, offsets=joined.offsets))
    joined.cages = cages
    report["unmatched"] = {"from": int(len(ending) - len(pairs)),
                           "to": int(len(starting) - len(pairs))}
    return Prepared(ReplaceCharacters("stitch", scene, joined), report, scene.revision)


register(OpSpec(
    "stitch",
    (Field("from", "cage", required=True, keyword="from_cage", doc="where paths end"),
     Field("to", "cage", required=True, keyword="to_cage", doc="where paths start"),
     Field("blend", "number", default=1.0, range=BLEND_RANGE,
           doc="seconds between a path's end and the next one's start")),
    "joins paths ending in one cage to paths starting in another (C1 gap fill)",
    prepare=prepare_stitch,
    menus=(MenuEntry("stitch", "&Stitch...", "&Cage", (),
                     "Join the paths that end in the first selected cage to those that start "
                     "in the second", selection="from_to", ask=("blend",)),),
    summary=lambda r: f"{r['joined']} joined, {r['unmatched']['from']} + "
                      f"{r['unmatched']['to']} left unmatched"))
