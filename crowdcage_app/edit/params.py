"""``EditParams``: the user parameters of the editing tools (the editor's parameters
panel, ``crowdcage edit``'s options), with their defaults."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..scene.model import Cage
from .collision_edit import MAX_PUSH, WAIT_COST
from .frame_bounds import MAX_AMPLIFICATION
from .handles import DRAG_MODELS
from .history import MAX_BYTES, MAX_STEPS


@dataclass
class EditParams:
    """User parameters of the editing tools (the editor's parameters panel)."""

    margin: float = 1.0                   # spatial cage clearance, metres
    max_vertices: int = 40                # boundary vertices of a new cage
    temporal_margin: float = 0.5          # temporal cage clearance, scaled units
    temporal_scale: tuple[float, float] = (1.0, 1.0)  # (seconds, rows) per unit
    padding_depth: float | None = None    # metres; None: half of each path's length
    temporal_padding_depth: float | None = None  # seconds; None: half of each track
    edge_ratio: tuple[float, float] = (0.5, 2.0)      # spatial snapback range
    interval_ratio: tuple[float, float] = (0.3, 3.0)  # temporal snapback range
    weights: dict[str, float] = field(default_factory=lambda: {"c": 100.0, "m": 20.0, "b": 20.0})
    collision_radius: float = 0.5         # metres
    collision_strategy: str = "auto"      # "auto" (walkers may wait), "spatial", "temporal"
    collision_max_push: float = MAX_PUSH  # metres: auto keeps a push-only result within it
    collision_wait_cost: float = WAIT_COST   # auto: a second of waiting against a metre aside
    boundary_interactions: str = Cage.BOUNDARY_INTERACTIONS[0]   # new spatial cages
    max_amplification: float = MAX_AMPLIFICATION   # no point of a frame moves more x the handle
    drag_model: str = DRAG_MODELS[0]      # "landing" (hard handles, bounded frames) or "paper"
    history_steps: int = MAX_STEPS        # undo steps kept
    history_mb: float = MAX_BYTES / 2**20  # memory the undo steps may hold beyond the scene

    def cage_params(self, space: str, margin: float | None = None,
                    max_vertices: int | None = None) -> dict[str, Any]:
        """Keyword arguments for building a cage in ``space``."""
        params: dict[str, Any] = {
            "margin": margin if margin is not None else (
                self.margin if space == "spatial" else self.temporal_margin),
            "max_vertices": max_vertices if max_vertices is not None else self.max_vertices,
            "padding_depth": self.padding_depth if space == "spatial" else self.temporal_padding_depth,
        }
        if space == "temporal":
            params["scale"] = self.temporal_scale
        return params
