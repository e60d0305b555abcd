"""Collision avoidance (section 6) over the scene, and parting cages laid over each other."""

from __future__ import annotations

from ..collision_edit import summary
from ..registry import Field, MenuEntry, OpSpec, register

# The ranges are checked by collision_edit, which names them.
RADIUS = Field("radius", "json", doc="metres")
STRATEGY = Field("strategy", "json")

register(OpSpec(
    "avoid_collisions",
    (RADIUS, Field("max_iterations", "json"), Field("obstacles_only", "bool", default=False),
     STRATEGY, Field("max_push", "json", doc="metres"), Field("wait_cost", "json")),
    "collision avoidance between characters and with obstacles",
    prepare=lambda s, **a: s.prepare_avoid_collisions(**a), cancellable=True, summary=summary,
    label="resolve collisions",
    menus=(MenuEntry("resolve", "&Resolve Collisions", "&Cage",
                     tip="Push colliding characters apart and out of obstacles (section 6), "
                         "radius from the parameters panel"),)))

register(OpSpec(
    "resolve_overlap",
    (Field("cages", "cages", required=True), RADIUS,
     Field("keep", "choice", default="original", choices=("original", "merged")), STRATEGY),
    "parts the characters of spatial cages laid over each other (only their points move)",
    prepare=lambda s, cages, **a: s.prepare_resolve_overlap(cages, **a), cancellable=True,
    summary=summary,
    selects=lambda report: ([report["cages"]["id"]] if "id" in report["cages"]
                           else list(report["cages"]["cage_ids"])),
    menus=(MenuEntry("overlap_keep", "Resolve &Overlap (Keep Cages)", "&Cage",
                     tip="Part the characters of the selected cages laid over each other; "
                         "rebuild the cages around them", selection="several",
                     fixed={"keep": "original"}),
           MenuEntry("overlap_merge", "Resolve Overlap (Merge &Into One Cage)", "&Cage",
                     tip="Part the characters of the selected cages laid over each other; one "
                         "new cage around all of them", selection="several",
                     fixed={"keep": "merged"}))))
