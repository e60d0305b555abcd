"""The drag gesture as script ops: ``drag`` plays its handles' moves, ``release`` snaps
back; together one undo step (:class:`~crowdcage_app.edit.commands.MoveCagePoints`)."""

from __future__ import annotations

from ..handles import DRAG_MODELS
from ..registry import Field, OpSpec, register
from .cages import CAGE

register(OpSpec(
    "drag", (CAGE, Field("handles", "json", required=True), Field("pins", "json", default=()),
             Field("model", "choice", choices=DRAG_MODELS)),
    "moves handles to their targets as 10 mouse moves of the gesture's solve",
    apply=lambda s, cage_id, handles, pins=(), model=None: s.drag(cage_id, handles, pins,
                                                                  model=model),
    gesture=True))

register(OpSpec(
    "release", (CAGE,), "snapback into the ratio range; a drag and its release are one step",
    apply=lambda s, cage_id: s.release(cage_id), gesture=True))
