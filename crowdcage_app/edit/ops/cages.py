"""The cage operations of section 4: lasso, cut, merge, append, crop, convert, delete and
the boundary-interactions setting.  Their computation lives in the session and in
:mod:`crowdcage_app.geometry.cage_ops`; this module only declares them."""

from __future__ import annotations

from ...scene.model import Cage
from ..handles import EditError
from ..registry import Field, MenuEntry, OpSpec, register

CAGE = Field("cage", "cage", required=True, keyword="cage_id", doc="the cage's id")
MODES = Cage.BOUNDARY_INTERACTIONS


def _merge(session, cages, cage_id=None):
    if len(cages) != 2:
        raise EditError('"cages" must list exactly two cage ids')
    return session.prepare_merge(cages[0], cages[1], cage_id)


def _cut(session, cage_id, line, ids=None):
    if ids is not None and (not isinstance(ids, list) or len(ids) != 2
                            or not all(isinstance(i, str) for i in ids)):
        raise EditError(f'"ids" must list two new cage ids, got {ids!r}')
    return session.prepare_cut(cage_id, line, ids)


register(OpSpec(
    "lasso",
    (Field("polygon", "points", required=True, doc="metres; temporal: seconds and track rows"),
     Field("id", "new_id", keyword="cage_id"),
     Field("space", "choice", default="spatial", choices=("spatial", "temporal")),
     Field("margin", "json"), Field("max_vertices", "json"),   # checked by the cage builder
     Field("boundary_interactions", "choice", choices=MODES)),
    "a cage around the free path points inside the polygon",
    prepare=lambda s, **a: s.prepare_lasso(**a), selects=lambda new: [new],
    summary=lambda new: f"cage {new}"))

register(OpSpec(
    "cut", (CAGE, Field("line", "points", required=True), Field("ids", "json")),
    "cuts a cage in two along a polyline; padding along the cut",
    prepare=_cut, selects=list))

register(OpSpec(
    "merge", (Field("cages", "cages", required=True, doc="two ids"),
              Field("id", "new_id", keyword="cage_id")),
    "one cage for both", prepare=_merge, selects=lambda new: [new],
    menus=(MenuEntry("merge", "&Merge", "&Cage", ("M",), "Merge the two selected cages",
                     selection="two", toolbar=True),)))

register(OpSpec(
    "append", (CAGE, Field("polygon", "points", required=True)),
    "adds the free points inside the polygon",
    prepare=lambda s, cage_id, polygon: s.prepare_append(cage_id, polygon)))

register(OpSpec(
    "crop", (CAGE, Field("polygon", "points", required=True)),
    "keeps only the points of the cage inside the polygon",
    prepare=lambda s, cage_id, polygon: s.prepare_crop(cage_id, polygon)))

register(OpSpec(
    "convert", (CAGE, Field("id", "new_id", keyword="new_id")),
    "a spatial cage becomes a temporal one around the same points, and back",
    prepare=lambda s, cage_id, new_id=None: s.prepare_convert(cage_id, new_id),
    selects=lambda new: [new],
    menus=(MenuEntry("convert", "Convert Space / &Time", "&Cage", ("T",),
                     "Turn the selected cage into a temporal one, or back", selection="cage",
                     toolbar=True),)))

register(OpSpec(
    "delete", (CAGE,), "removes a cage (its points stay where they are)",
    prepare=lambda s, cage_id: s.prepare_delete_cage(cage_id), job=False,
    menus=(MenuEntry("delete", "&Delete Cage", "&Cage", ("Del",),
                     "Remove the selected cages (the paths stay)", selection="each",
                     toolbar=True),)))

register(OpSpec(
    "set_cage", (CAGE, Field("boundary_interactions", "choice", required=True, choices=MODES)),
    "what the spatial cage's drags do with interactions at its boundary; carry rebuilds the "
    "cage with the partners' frames",
    prepare=lambda s, cage_id, boundary_interactions: s.prepare_set_cage(
        cage_id, boundary_interactions),
    summary=lambda _: "boundary interactions set"))
