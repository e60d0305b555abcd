"""Re-ordering the time tracks (the track view's rows); temporal cages follow them."""

from __future__ import annotations

from ...geometry.tracks import TRACK_KEYS
from ..registry import Field, MenuEntry, OpSpec, register


def _entry(key: str, text: str, tip: str) -> MenuEntry:
    return MenuEntry(f"sort_{key}", text, "T&racks", submenu="&Sort Tracks", tip=tip,
                     fixed={"key": key})


register(OpSpec(
    "sort_tracks",
    (Field("key", "choice", required=True, choices=TRACK_KEYS),
     Field("angle", "number", range=(-1e3, 1e3), doc="radians, for axis"),
     Field("cage", "cage", doc="for timing"), Field("order", "json", doc="for explicit")),
    "re-orders the time tracks; temporal cages follow their tracks",
    prepare=lambda s, **a: s.prepare_sort_tracks(**a), job=False,
    summary=lambda remade: (f"temporal cage {', '.join(remade)} made anew around its tracks "
                            f"at their new rows" if remade else "done"),
    menus=(_entry("id", "by &Id", "Sort the tracks by character id"),
           _entry("x", "by &x", "Sort by x at the first frame"),
           _entry("y", "by &y", "Sort by y at the first frame"))))
