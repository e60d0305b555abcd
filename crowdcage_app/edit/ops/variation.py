"""Per-character variation after Golaem's noise and seed: the ``jitter`` field of
transform, paste, duplicate and retime."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...geometry.placement import RetimeError, jitter
from ..handles import EditError
from ..registry import Field

JITTER = Field("jitter", "json",
               doc='{"translate": m, "rotate": deg, "time": s, "seed": n}: per-character '
                   'random offsets, the same for the same seed')
_KEYS = ("translate", "rotate", "time", "seed")


def parse_jitter(value: Any, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The jitter of ``n`` characters (offsets (n, 2) m, angles (n,) deg, shifts (n,) s)
    from a ``jitter`` field, or None without one.

    Raises
    ------
    EditError
        Not an object of :data:`_KEYS`, or a value out of its range (named).
    """
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) - set(_KEYS):
        raise EditError(f"jitter: must be an object with {', '.join(_KEYS)}, got {value!r}")
    try:
        return jitter(n, **value)
    except ValueError as exc:
        raise EditError(f"jitter: {exc}") from None


def retime_message(scene, exc: RetimeError) -> str:
    """``exc``'s line with the track named as the user knows it (id and name)."""
    return str(exc).replace(f"character {exc.character}", scene.describe(exc.character), 1)
