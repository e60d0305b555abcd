"""``EditSession``: the one headless entry point for editing, used by the GUI and the CLI.

Every method that changes the scene builds a command and pushes it on the session's
:class:`~crowdcage_app.edit.history.History`, so each is undoable and undo restores
every array bit for bit.  A method that fails raises :class:`CageError` (or another
:class:`SceneError`) with a one-line message before anything changes.

The long edits (the cage operations, collision avoidance, attaching a clip) come in
two halves as well: ``prepare_<op>`` computes the edit and changes nothing, returning
a :class:`Prepared`; :meth:`EditSession.commit` applies it as one undo step.  The
editor prepares off the UI thread and commits on it, so a cancelled edit is a
prepared one that is dropped: the scene and the undo/redo history stay exactly as
they were.  ``<op>`` itself is the two in a row.

Invariant: a path point belongs to at most one cage of the scene, spatial or temporal.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..geometry import cage_ops
from ..geometry.cage_build import CageError, build_cage, cage_params, make_cage
from ..geometry.mvc import mean_value_coordinates
from ..geometry.tracks import track_locations, track_order
from ..scene.model import Cage, Scene
from ..solve.cage_terms import carried_points
from ..solve.enclosed_update import EnclosedWeights
from .commands import (AttachClip, MoveCagePoints, ReplaceCages, ReplacePaths,
                       ReplaceTrackRows)
from .history import Command, History
from .quality import changed_interactions
from .handles import EditError, Handle, check_model
from .params import EditParams
from .spatial_edit import SpatialGesture
from .temporal_edit import TemporalGesture

Gesture = SpatialGesture | TemporalGesture


@dataclass(frozen=True)
class Prepared:
    """An edit computed against one state of the scene and not applied.

    Attributes
    ----------
    command : Command or None
        What :meth:`EditSession.commit` pushes on the history; None when the edit
        finds nothing to change (no undo step).
    result : Any
        What the edit returns once committed (a new cage id, a report...).
    revision : int
        ``scene.revision`` when the computation started: a commit after any other
        change of the scene is refused.
    ends_drag : bool
        Committing closes an open drag gesture (the edit moves points or cages).
    """

    command: Command | None
    result: Any
    revision: int
    ends_drag: bool = True


def mouse_path(start: np.ndarray, targets: np.ndarray, frames: int) -> list[np.ndarray]:
    """The handle targets of a scripted drag, as ``frames`` even mouse moves.

    Parameters
    ----------
    start, targets : (h, 2) float64
    frames : int

    Returns
    -------
    list of (h, 2) float64
        The last is ``targets``.  :meth:`EditSession.drag` and the editor's script
        runner (``DragController.drive``) both play these.
    """
    start = np.asarray(start, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64).reshape(start.shape)
    return [start + (targets - start) * (k / frames) for k in range(1, frames + 1)]


class EditSession:
    """Headless editing of one scene with one undo history.

    Parameters
    ----------
    scene : Scene
        Edited in place; the session owns it while editing.
    params : EditParams, optional
    """

    def __init__(self, scene: Scene, params: EditParams | None = None) -> None:
        self.scene = scene
        self.params = params or EditParams()
        self.history = History(scene, self.params.history_steps,
                               int(self.params.history_mb * 2**20))
        self._gesture: Gesture | None = None
        #: The float32 weights of the last spatial cage dragged (half the bytes of its
        #: coordinates), for the next drag of the same cage.
        self._enclosed_weights: EnclosedWeights | None = None
        #: What the ``copy`` op copied: ``(characters, centroid)``, a scene of the
        #: enclosed parts of the paths and the (2,) point a paste turns them about.
        self.clipboard: tuple[Scene, np.ndarray] | None = None

    # -- look-ups -----------------------------------------------------------------------
    def cage(self, cage_id: str) -> Cage:
        """The cage called ``cage_id``; :class:`CageError` naming the known ones if none."""
        for cage in self.scene.cages:
            if cage.id == cage_id:
                return cage
        known = ", ".join(repr(c.id) for c in self.scene.cages) or "none"
        raise CageError(f"no cage {cage_id!r} (cages: {known})")

    def locations(self, space: str, rows: np.ndarray | None = None) -> np.ndarray:
        """Where every path point sits in ``space``: ``(P, 2)``.

        Spatial: the path points.  Temporal: (reference time, track row), with the
        scene's current rows unless a temporal cage's own ``rows`` are given.
        """
        if space == "spatial":
            return self.scene.points
        if space == "temporal":
            return track_locations(self.scene.times, self.scene.offsets,
                                   self.scene.track_rows if rows is None else rows)
        raise CageError(f"unknown space {space!r}: use 'spatial' or 'temporal'")

    def cage_locations(self, cage: Cage) -> np.ndarray:
        """Locations of all points in the space (and rows) of ``cage``: ``(P, 2)``."""
        return self.locations(cage.space, cage.rows if cage.space == "temporal" else None)

    def taken(self, *except_ids: str) -> list[Cage]:
        """The cages other than ``except_ids``: their points are not free for a lasso."""
        return [c for c in self.scene.cages if c.id not in except_ids]

    def new_id(self, prefix: str = "c", also_used: Sequence[str] = ()) -> str:
        """The first id ``prefix1``, ``prefix2``, ... unused by cages and ``also_used``."""
        used = {c.id for c in self.scene.cages} | set(also_used)
        k = 1
        while f"{prefix}{k}" in used:
            k += 1
        return f"{prefix}{k}"

    def check_new_id(self, cage_id: str | None, free: Sequence[str] = ()) -> str:
        if cage_id is None:
            return self.new_id()
        if not isinstance(cage_id, str) or not cage_id:
            raise CageError(f"cage id must be a non-empty string, got {cage_id!r}")
        if cage_id not in free and any(c.id == cage_id for c in self.scene.cages):
            raise CageError(f"cage id {cage_id!r} is already used")
        return cage_id

    def _replacing(self, revision: int, label: str, remove: Sequence[str], add: Sequence[Cage],
                   result: Any = None) -> Prepared:
        """The cage list without ``remove`` and with ``add``, prepared."""
        after = [c for c in self.scene.cages if c.id not in remove] + list(add)
        return Prepared(ReplaceCages(label, self.scene.cages, after), result, revision)

    # -- prepared edits --------------------------------------------------------------------
    def commit(self, prepared: Prepared) -> Any:
        """Apply a prepared edit as one undo step; returns its ``result``.

        Raises
        ------
        EditError
            The scene changed since the edit was prepared; nothing is done.
        """
        if prepared.command is None:       # nothing to change: no undo step
            return prepared.result
        if prepared.revision != self.scene.revision:
            raise EditError(f"{prepared.command.label}: the scene changed while it was being "
                            f"computed; nothing done")
        if prepared.ends_drag:
            self._gesture = None
        self.history.push(prepared.command)
        return prepared.result

    # -- cage operations -------------------------------------------------------------
    def lasso(self, polygon: Any, space: str = "spatial", margin: float | None = None,
              max_vertices: int | None = None, cage_id: str | None = None,
              boundary_interactions: str | None = None) -> str:
        """Make a cage around the free points inside ``polygon`` (q, 2); returns its id.

        ``boundary_interactions`` (spatial cages: ``keep``, ``relax`` or ``carry``;
        default :attr:`EditParams.boundary_interactions`) says what its drags do with
        interactions the boundary cuts.
        """
        return self.commit(self.prepare_lasso(polygon, space, margin, max_vertices, cage_id,
                                              boundary_interactions))

    def prepare_lasso(self, polygon: Any, space: str = "spatial", margin: float | None = None,
                      max_vertices: int | None = None, cage_id: str | None = None,
                      boundary_interactions: str | None = None) -> Prepared:
        """:meth:`lasso`, computed and not applied."""
        revision = self.scene.revision
        cage_id = self.check_new_id(cage_id)
        params = self.params.cage_params(space, margin, max_vertices)
        if space == "spatial":
            params["boundary_interactions"] = (boundary_interactions if boundary_interactions
                                               is not None else self.params.boundary_interactions)
        elif space == "temporal" and boundary_interactions is not None:
            raise CageError("boundary_interactions: only spatial cages have it")
        cage = build_cage(cage_id, space, np.asarray(polygon, dtype=np.float64),
                          self.locations(space), offsets=self.scene.offsets,
                          taken=self.taken(), **params)
        if cage.params.get("boundary_interactions") == "carry":
            cage = self._carrying(cage)
        return self._replacing(revision, "lasso", (), [cage], cage_id)

    def set_cage(self, cage_id: str, boundary_interactions: str) -> None:
        """Change what a spatial cage's drags do with interactions at its boundary.

        ``carry`` adds the outside partners' interacting frames to the cage (rebuilt
        around its points as they are now, which become its rest shape); ``keep`` and
        ``relax`` change only the setting, so switching away from ``carry`` keeps the
        frames it added.  One undo step; none when the cage has the setting already.
        """
        self.commit(self.prepare_set_cage(cage_id, boundary_interactions))

    def prepare_set_cage(self, cage_id: str, boundary_interactions: str) -> Prepared:
        """:meth:`set_cage`, computed and not applied."""
        revision = self.scene.revision
        cage = self.cage(cage_id)
        if cage.space != "spatial":
            raise CageError(f"cage {cage_id!r} is temporal: boundary_interactions is a "
                            f"setting of spatial cages")
        if boundary_interactions not in Cage.BOUNDARY_INTERACTIONS:
            raise CageError(f"boundary_interactions: {boundary_interactions!r} is not one of "
                            f"{', '.join(Cage.BOUNDARY_INTERACTIONS)}")
        if cage.boundary_interactions == boundary_interactions:
            return Prepared(None, None, revision, ends_drag=False)
        params = cage_params("spatial", base=cage.params,
                             boundary_interactions=boundary_interactions)
        changed = dataclasses.replace(cage, params=params)
        if boundary_interactions == "carry":
            changed = self._carrying(changed)
        # In place: the cage keeps its position in the list (and so its colour).
        after = [changed if c.id == cage_id else c for c in self.scene.cages]
        return Prepared(ReplaceCages("set cage", self.scene.cages, after), None, revision)

    def _carrying(self, cage: Cage) -> Cage:
        """``cage`` rebuilt with the outside partners of the interactions it cuts.

        The partners' frames that another cage holds stay outside (a point belongs to
        at most one cage); the cage keeps its deformed shape only when nothing is added.
        """
        inter = self.scene.spatial
        free = np.ones(self.scene.n_points, dtype=bool)
        for other in self.taken(cage.id):
            free[other.point_indices] = False
        extra = carried_points(cage.point_indices, self.scene.offsets, inter.a, inter.i,
                               inter.b, inter.j, free)
        if not len(extra):
            return cage
        return self.rebuilt(cage, np.union1d(cage.point_indices, extra), self.scene.points,
                             self.scene.times)

    def cut(self, cage_id: str, polyline: Any, ids: Sequence[str] | None = None) -> tuple[str, str]:
        """Cut a cage in two along ``polyline`` (q, 2); returns the two new ids."""
        return self.commit(self.prepare_cut(cage_id, polyline, ids))

    def prepare_cut(self, cage_id: str, polyline: Any, ids: Sequence[str] | None = None
                    ) -> Prepared:
        """:meth:`cut`, computed and not applied."""
        revision = self.scene.revision
        cage = self.cage(cage_id)
        a = self.check_new_id(ids[0] if ids else None, free=(cage_id,))
        b = self.check_new_id(ids[1] if ids else self.new_id(also_used=(a,)), free=(cage_id,))
        if a == b:
            raise CageError(f"cut needs two different ids, got {a!r} twice")
        first, second = cage_ops.cut(cage, np.asarray(polyline, dtype=np.float64),
                                     self.cage_locations(cage), self.scene.offsets, new_ids=(a, b))
        return self._replacing(revision, "cut", (cage_id,), [first, second], (a, b))

    def merge(self, a: str, b: str, cage_id: str | None = None) -> str:
        """Merge cages ``a`` and ``b`` into one; returns its id."""
        return self.commit(self.prepare_merge(a, b, cage_id))

    def prepare_merge(self, a: str, b: str, cage_id: str | None = None) -> Prepared:
        """:meth:`merge`, computed and not applied."""
        revision = self.scene.revision
        if a == b:
            raise CageError(f"cannot merge cage {a!r} with itself")
        first, second = self.cage(a), self.cage(b)
        new = self.check_new_id(cage_id, free=(a, b))
        merged = cage_ops.merge(first, second, self.cage_locations(first), self.scene.offsets,
                                new_id=new)
        return self._replacing(revision, "merge", (a, b), [merged], new)

    def append(self, cage_id: str, polygon: Any) -> None:
        """Add the free points inside ``polygon`` to a cage."""
        self.commit(self.prepare_append(cage_id, polygon))

    def prepare_append(self, cage_id: str, polygon: Any) -> Prepared:
        """:meth:`append`, computed and not applied."""
        revision = self.scene.revision
        cage = self.cage(cage_id)
        grown = cage_ops.append(cage, np.asarray(polygon, dtype=np.float64),
                                self.cage_locations(cage), self.scene.offsets,
                                taken=self.taken(cage_id))
        return self._replacing(revision, "append", (cage_id,), [grown])

    def crop(self, cage_id: str, polygon: Any) -> None:
        """Keep only the points of a cage inside ``polygon``."""
        self.commit(self.prepare_crop(cage_id, polygon))

    def prepare_crop(self, cage_id: str, polygon: Any) -> Prepared:
        """:meth:`crop`, computed and not applied."""
        revision = self.scene.revision
        cage = self.cage(cage_id)
        cropped = cage_ops.crop(cage, np.asarray(polygon, dtype=np.float64),
                                self.cage_locations(cage), self.scene.offsets)
        return self._replacing(revision, "crop", (cage_id,), [cropped])

    def convert(self, cage_id: str, new_id: str | None = None) -> str:
        """Turn a spatial cage into a temporal one enclosing the same points, or back."""
        return self.commit(self.prepare_convert(cage_id, new_id))

    def prepare_convert(self, cage_id: str, new_id: str | None = None) -> Prepared:
        """:meth:`convert`, computed and not applied."""
        revision = self.scene.revision
        cage = self.cage(cage_id)
        new = self.check_new_id(new_id, free=(cage_id,))
        target = "temporal" if cage.space == "spatial" else "spatial"
        params = self.params.cage_params(target)
        if target == "spatial":
            params["boundary_interactions"] = self.params.boundary_interactions
        converted = cage_ops.convert(cage, self.scene, new_id=new, **params)
        return self._replacing(revision, "convert", (cage_id,), [converted], new)

    def delete_cage(self, cage_id: str) -> None:
        """Remove a cage (its points stay where they are)."""
        self.commit(self.prepare_delete_cage(cage_id))

    def prepare_delete_cage(self, cage_id: str) -> Prepared:
        """:meth:`delete_cage`, computed and not applied."""
        self.cage(cage_id)
        return self._replacing(self.scene.revision, "delete cage", (cage_id,), [])

    def sort_tracks(self, key: str, *, angle: float | None = None, cage: str | None = None,
                    order: Sequence[int] | None = None) -> list[str]:
        """Re-order the time tracks by ``key`` (id, x, y, axis, timing or explicit).

        Temporal cages follow their tracks (one undo step with the new order): a cage
        whose tracks keep their order and spacing moves with them, exactly; one whose
        tracks the new order reorders or spreads apart is made anew around its frames
        at the new rows, its rest shape the current one.

        Returns
        -------
        list of str
            The ids of the cages made anew.
        """
        return self.commit(self.prepare_sort_tracks(key, angle=angle, cage=cage, order=order))

    def prepare_sort_tracks(self, key: str, *, angle: float | None = None,
                            cage: str | None = None, order: Sequence[int] | None = None
                            ) -> Prepared:
        """:meth:`sort_tracks`, computed and not applied."""
        revision = self.scene.revision
        rows = track_order(self.scene, key, angle=angle,
                           cage=self.cage(cage) if cage is not None else None, order=order)
        cages, remade = [], []
        for c in self.scene.cages:
            moved, made = self._at_rows(c, rows) if c.space == "temporal" else (c, False)
            cages.append(moved)
            if made:
                remade.append(c.id)
        # A temporal cage that moved ends an open drag on it (the gesture holds the old one).
        moved = any(a is not b for a, b in zip(cages, self.scene.cages))
        return Prepared(ReplaceTrackRows(self.scene.track_rows, rows, self.scene.cages, cages),
                        remade, revision, ends_drag=moved)

    # -- dragging -----------------------------------------------------------------------
    def begin_drag(self, cage_id: str, handles: Sequence[dict],
                   pins: Sequence[dict] = (), model: str | None = None) -> Gesture:
        """Start a gesture on a cage: parse handles (script form) and precompute the solve.

        ``model`` is one of :data:`~crowdcage_app.edit.handles.DRAG_MODELS` (default
        :attr:`EditParams.drag_model`).

        Nothing changes until :meth:`apply_drag`.  The GUI's solver thread calls the
        returned gesture's ``solve`` itself and ends the drag through :meth:`finish_drag`,
        as :meth:`release` does.
        """
        cage = self.cage(cage_id)
        dragged = [Handle.parse(h, dragged=True) for h in handles]
        pinned = [Handle.parse(p, dragged=False) for p in pins]
        model = check_model(self.params.drag_model if model is None else model)
        if cage.space == "spatial":
            # Another cage's weights go before this gesture makes its own, lest both
            # be held at once.
            kept = self._enclosed_weights
            if kept is not None and not kept.for_arrays(cage.mvc, cage.padding):
                kept = self._enclosed_weights = None
            gesture: Gesture = SpatialGesture(self.scene, cage, dragged, pinned, self.params.weights,
                                              self.params.edge_ratio, self.params.max_amplification,
                                              model, kept)
            self._enclosed_weights = gesture.enclosed.weights
        else:
            gesture = TemporalGesture(self.scene, cage, dragged, pinned, self.params.weights,
                                      self.params.interval_ratio, model)
        self._gesture = gesture
        return gesture

    def apply_drag(self, gesture: Gesture, boundary: np.ndarray, label: str = "drag",
                   values: np.ndarray | None = None) -> None:
        """Commit a solved boundary ``(m, 2)`` of ``gesture`` (merged into its undo step).

        ``values`` are ``gesture.values(boundary)`` when the caller (the editor's solver
        thread) has them already; the update product is then not done twice.
        """
        boundary = np.asarray(boundary, dtype=np.float64)
        values = gesture.values(boundary) if values is None else np.asarray(values, dtype=np.float64)
        mesh = gesture.mesh(boundary)
        if not (np.isfinite(values).all() and np.isfinite(mesh).all()):
            raise EditError(f"cage {gesture.cage.id!r}: the solve gave non-finite positions; "
                            f"scene unchanged")
        cage = self.cage(gesture.cage.id)
        self.history.push(MoveCagePoints(
            label, gesture.number, gesture.field, gesture.cage.point_indices, values,
            gesture.cage, dataclasses.replace(cage, deformed=mesh)),
            merge=True)

    def drag(self, cage_id: str, handles: Sequence[dict], pins: Sequence[dict] = (),
             frames: int = 10, model: str | None = None) -> dict[str, float]:
        """Drag handles to their targets, as ``frames`` mouse moves; returns timings.

        Each frame runs the warm-started ARAP iterations, as the editor does while the
        mouse moves; the result lands in the scene as one undo step with the release.
        ``model``: as in :meth:`begin_drag`.
        """
        gesture = self.begin_drag(cage_id, handles, pins, model)
        targets = np.array([Handle.parse(h, dragged=True).to for h in handles]).reshape(-1, 2)
        start = time.perf_counter()
        for moved in mouse_path(gesture.dragged_start, targets, frames):
            boundary = gesture.solve(moved)
        solve_ms = (time.perf_counter() - start) * 1e3 / frames
        start = time.perf_counter()
        self.apply_drag(gesture, boundary)
        return {"solve_ms": solve_ms, "update_ms": (time.perf_counter() - start) * 1e3}

    def release(self, cage_id: str) -> dict[str, Any]:
        """End the drag on a cage: snap back into the edge-ratio range (one undo step)."""
        gesture = self._gesture
        if gesture is None or gesture.cage.id != cage_id:
            raise EditError(f"cage {cage_id!r} is not being dragged: drag it before a release")
        return self.finish_drag(gesture)

    def finish_drag(self, gesture: Gesture, snap: bool = True) -> dict[str, Any]:
        """Commit a gesture's last frame, merged into its undo step; returns a report.

        ``snap``: the release, which snaps back into the ratio range and closes the
        gesture; the report has ``snapback_ms``, ``method``, the ratio range, the drag
        ``model``, where the handles landed (``landing``, the gesture's :meth:`landing`)
        and for spatial cages what happened at the boundary
        (:meth:`_spatial_release_report`).
        Without it the frame is committed as it is and the gesture stays open (an edit
        script's drag op before its release op).  The editor's solver thread and
        :meth:`release` both end drags here.
        """
        if not snap:
            self.apply_drag(gesture, gesture.solution)
            return {}
        self._gesture = None
        start = time.perf_counter()
        spatial = gesture.cage.space == "spatial"
        # A spatial gesture's frames kept its range (the parameters' range, widened to
        # take in a cage that began the drag outside it): the release keeps the last.
        boundary = gesture.snapback(gesture.ratio if spatial else self.params.interval_ratio)
        snapback_ms = (time.perf_counter() - start) * 1e3
        self.apply_drag(gesture, boundary, label="drag")
        result = gesture.snap_result
        out = {"snapback_ms": snapback_ms, "method": result.method,
               ("edge_ratio_range" if spatial else "interval_ratio_range"):
                   [result.ratio_min, result.ratio_max],
               "model": gesture.model, "landing": gesture.landing()}
        if spatial:
            out.update(self._spatial_release_report(gesture))
        return out

    def _spatial_release_report(self, gesture: SpatialGesture) -> dict[str, Any]:
        """Where the handles landed and, for ``relax``, the left-out interactions that changed."""
        report: dict[str, Any] = {"boundary_interactions": gesture.mode,
                                  "cut_interactions": int(len(gesture.cut))}
        if gesture.mode == "relax":
            before = self.scene.points.copy()
            before[gesture.cage.point_indices] = gesture.values_now
            report["relaxed_interactions"] = int(len(gesture.relaxed))
            report["relaxed_changed"] = changed_interactions(
                before, self.scene.points, self.scene.offsets, self.scene.spatial,
                gesture.relaxed).tolist()
        return report

    def attach_clip(self, clip: Any, characters: Sequence[int] | None = None) -> int:
        """Give a BVH clip (a path or a loaded ``Clip``) to characters (default: all).

        Returns the clip's index in ``scene.clips``.  Undoable.
        """
        return self.commit(self.prepare_attach_clip(clip, characters))

    def prepare_attach_clip(self, clip: Any, characters: Sequence[int] | None = None
                            ) -> Prepared:
        """:meth:`attach_clip`, computed and not applied.

        The clip is read, analysed and given out on a scratch copy of the scene's clip
        fields (``motion.attach.attach_clip``), which the command then swaps in.
        """
        from ..motion.attach import attach_clip, load_clip

        revision = self.scene.revision
        if not hasattr(clip, "arrays"):
            clip = load_clip(clip)
        chosen = None if characters is None else np.asarray(characters, dtype=np.int64)
        before = AttachClip.state(self.scene)
        clips, clip_index, clip_phase = AttachClip.state(self.scene)   # changed in place
        scratch = dataclasses.replace(self.scene, clips=clips, clip_index=clip_index,
                                      clip_phase=clip_phase)
        index = attach_clip(scratch, clip, chosen)
        return Prepared(AttachClip(before, AttachClip.state(scratch)), index, revision,
                        ends_drag=False)

    def avoid_collisions(self, radius: float | None = None, max_iterations: int | None = None,
                         obstacles_only: bool = False, strategy: str | None = None,
                         progress: Any = None, cancel: Any = None,
                         max_push: float | None = None,
                         wait_cost: float | None = None) -> dict[str, Any]:
        """Resolve collisions between characters and with obstacles (section 6): one step.

        Cages whose points moved are rebuilt around the new positions in the same undo
        step (their coordinates would be stale).  Returns the report of
        :func:`crowdcage_app.edit.collision_edit.avoid_collisions`.
        """
        return self.commit(self.prepare_avoid_collisions(radius, max_iterations, obstacles_only,
                                                         strategy, progress, cancel, max_push,
                                                         wait_cost))

    def prepare_avoid_collisions(self, radius: float | None = None,
                                 max_iterations: int | None = None, obstacles_only: bool = False,
                                 strategy: str | None = None, progress: Any = None,
                                 cancel: Any = None, max_push: float | None = None,
                                 wait_cost: float | None = None) -> Prepared:
        """:meth:`avoid_collisions`, computed and not applied."""
        from .collision_edit import avoid_collisions as resolve

        revision = self.scene.revision
        scene = self.scene
        points, times, report = resolve(
            scene, self.params.collision_radius if radius is None else radius,
            50 if max_iterations is None else max_iterations, obstacles_only,
            self.params.collision_strategy if strategy is None else strategy, progress, cancel,
            self.params.collision_max_push if max_push is None else max_push,
            self.params.collision_wait_cost if wait_cost is None else wait_cost)
        stale = set(report["stale_cages"])
        after = [self.rebuilt(c, c.point_indices, points, times) if c.id in stale else c
                 for c in scene.cages]
        command = ReplacePaths("avoid collisions", (scene.points, scene.times), (points, times),
                               cages=(scene.cages, after))
        return Prepared(command, report, revision)

    def resolve_overlap(self, cage_ids: Sequence[str], radius: float | None = None,
                        keep: str = "original", strategy: str | None = None,
                        progress: Any = None, cancel: Any = None) -> dict[str, Any]:
        """Part the characters of spatial cages laid over each other (a crossing): one step.

        Only their points move.  ``keep="original"`` rebuilds the cages around the moved
        points, ``"merged"`` replaces them by one new cage around all of them (its id
        in ``report["cages"]["id"]``).  Returns the report of
        :func:`crowdcage_app.edit.collision_edit.resolve_cage_overlap`.
        """
        return self.commit(self.prepare_resolve_overlap(cage_ids, radius, keep, strategy,
                                                        progress, cancel))

    def prepare_resolve_overlap(self, cage_ids: Sequence[str], radius: float | None = None,
                                keep: str = "original", strategy: str | None = None,
                                progress: Any = None, cancel: Any = None) -> Prepared:
        """:meth:`resolve_overlap`, computed and not applied."""
        from .collision_edit import resolve_cage_overlap

        revision = self.scene.revision
        scene = self.scene
        points, times, report = resolve_cage_overlap(
            scene, cage_ids, self.params.collision_radius if radius is None else radius,
            strategy=self.params.collision_strategy if strategy is None else strategy,
            keep=keep, progress=progress, cancel=cancel, max_push=self.params.collision_max_push,
            wait_cost=self.params.collision_wait_cost)
        ids = set(cage_ids)
        if keep == "merged":
            first = self.cage(next(iter(cage_ids)))
            index = np.asarray(report["cages"]["point_indices"], dtype=np.int64)
            new_id = self.new_id()
            report["cages"]["id"] = new_id
            after = ([c for c in scene.cages if c.id not in ids]
                     + [self.rebuilt(first, index, points, times, new_id)])
        else:
            after = [self.rebuilt(c, c.point_indices, points, times) if c.id in ids else c
                     for c in scene.cages]
        command = ReplacePaths("resolve overlap", (scene.points, scene.times), (points, times),
                               cages=(scene.cages, after))
        return Prepared(command, report, revision)

    def rebuilt(self, cage: Cage, point_indices: np.ndarray, points: np.ndarray,
                times: np.ndarray, cage_id: str | None = None,
                rows: np.ndarray | None = None, offsets: np.ndarray | None = None) -> Cage:
        """``cage`` made anew (same space and parameters) around moved points or times;
        a temporal cage at its own rows, or at ``rows (N,)``; ``offsets (N + 1,)`` of
        ``points`` when the characters are not the scene's (an op that joins them)."""
        temporal = cage.space == "temporal"
        offsets = self.scene.offsets if offsets is None else offsets
        rows = cage.rows if rows is None else np.asarray(rows, dtype=np.float64)
        where = track_locations(times, offsets, rows) if temporal else points
        params = {k: v for k, v in cage.params.items()
                  if k in ("margin", "max_vertices", "concavity", "scale", "padding_depth",
                           "boundary_interactions")}
        return make_cage(cage.id if cage_id is None else cage_id, cage.space, where,
                         point_indices, offsets=offsets,
                         rows=rows if temporal else None, **params)

    def _at_rows(self, cage: Cage, rows: np.ndarray) -> tuple[Cage, bool]:
        """A temporal cage at the tracks' new ``rows (N,)``, and whether it was made anew.

        Its tracks at one offset from their old rows (order and spacing kept): the cage
        moved by that offset (its coordinates taken again there, as a file would give
        them back).  Otherwise it is made anew around its frames there.
        """
        characters = np.unique(np.searchsorted(self.scene.offsets, cage.point_indices,
                                               side="right") - 1)
        shift = rows[characters] - cage.rows[characters]
        new_rows = np.asarray(rows, dtype=np.float64)
        if np.array_equal(new_rows, cage.rows):
            return cage, False
        if (shift == shift[0]).all():
            dy = np.array([0.0, float(shift[0])])
            moved = dataclasses.replace(
                cage, boundary=cage.boundary + dy, vertices=cage.vertices + dy,
                deformed=cage.deformed + dy if len(cage.deformed) else cage.deformed,
                rows=new_rows)
            if len(cage.rest):
                rest, scale = cage.rest + dy, np.asarray(cage.params.get("scale", (1.0, 1.0)))
                moved = dataclasses.replace(moved, rest=rest, mvc=mean_value_coordinates(
                    rest / scale, moved.boundary / scale))
            return moved, False
        return self.rebuilt(cage, cage.point_indices, self.scene.points, self.scene.times,
                             rows=new_rows), True

    # -- operations by name ------------------------------------------------------------------
    def run(self, op: str, **fields: Any) -> Any:
        """Apply the registered operation ``op`` (:mod:`.registry`) with its script fields.

        ``session.run("transform", cage="c1", rotate=30)`` is the script op
        ``{"op": "transform", "cage": "c1", "rotate": 30}``: one undo step.
        """
        from .registry import operations

        spec = operations().get(op)
        if spec is None:
            raise EditError(f"unknown op {op!r} (known: {', '.join(operations())})")
        return spec.run(self, fields)

    # -- history ------------------------------------------------------------------------
    def apply_history_budget(self) -> None:
        """Give the history the budget in :attr:`params` (the oldest steps over it go).

        Raises
        ------
        CageError
            A budget out of range: steps >= 1, memory >= 0 MB.
        """
        try:
            self.history.set_budget(self.params.history_steps, int(self.params.history_mb * 2**20))
        except (ValueError, TypeError) as exc:
            raise CageError(str(exc)) from None

    def undo(self) -> bool:
        """Undo the last step; False (and nothing changes) when there is none."""
        self._gesture = None  # an open drag refers to the state being undone
        return self.history.undo()

    def redo(self) -> bool:
        """Redo the last undone step; False when there is none."""
        self._gesture = None
        return self.history.redo()
