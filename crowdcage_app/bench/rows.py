"""The measurements of one Table 2 row (section 7 of the paper), headless.

:func:`bench_row` builds the row's scene (:func:`bench_scene`), puts ONE spatial cage
with the row's number of boundary vertices around everyone and stretches it as the
paper did ("We stretched the cages to make the system perform the full operation of
solving ARAP, matrix-vector multiplication, and solving snapback"): the boundary
vertices at the front of the walking block (largest x) are dragged forward by 60 %
of the block's length, the ones at its rear are pinned, so the edges next to the
dragged end stretch far beyond the ratio 2 and snapback has real work.  Figures, in
milliseconds, each the median over ``repeat`` runs in this process:

``solve_ms``
    One drag frame of warm-started ARAP iterations (``SpatialGesture.solve`` with
    ``bounded=False``, the paper's drag), for ``repeat`` mouse moves along the last
    half of the drag.
``undo_mb_per_drag``
    What the undo step of the drag and its release holds beyond the scene
    (``History.nbytes``), in MB: the enclosed points' values before and after.
``bounded_solve_ms``
    The editor's drag frame on the same stretch: the solve, projected into the edge
    range by the snapback and cut back to the amplification bound
    (``SpatialGesture.solve``).
``update_ms``
    The update of every enclosed point with the padding blend,
    ``SpatialGesture.values`` (what a commit writes): float32 weights, transposed, on
    the boundary's displacement, over blocks of points on both cores
    (:mod:`crowdcage_app.solve.enclosed_update`).
``frame_ms``
    Solve and update of one frame, timed together.
``snapback_ms``
    The spatial snapback solve of the release (``SpatialGesture.snapback``), each run
    from the same dragged state.
``temporal_snapback_ms``
    A temporal cage (same vertex count) over the middle half of every time track of
    a copy of the scene (``temporal_points`` frames); one of its vertices is dragged
    forward in time by the cage's duration with the earliest two pinned, which
    breaks the interval range [0.3, 3]; the warm temporal snapback of the release
    (``TemporalGesture.snapback``: the QP and the exact checks of every monotonicity
    pair around it), each run from the same dragged state.  The first, cold run is
    ``temporal_snapback_cold_ms``; ``temporal_qp_ms`` is the solver's own time within
    a warm run (``TemporalResult.qp_seconds``).
``laplacian_ms``
    The baseline of Kim et al. 2009 (:mod:`crowdcage_app.solve.laplacian`) on all path
    points, with the cage drag's handles moved to the nearest path points: both
    factorisations and solves of one update (``laplacian_prefactored_ms``: the solves
    alone, factors reused).  At most :data:`LAPLACIAN_REPEAT` runs: one takes seconds.
``floor_ms``
    A bare numpy product of a random matrix the size of the row's MVC matrix
    (points x m, row-major float64) with an (m, 2) array, the floor the targets
    refer to, with BLAS on every core (numpy's default; CrowdCage itself runs BLAS
    on one thread, :mod:`crowdcage_app.threads`).
``floor_t_ms``, ``floor_t32_ms``
    The floor with the matrix stored transposed, ``(2, m) @ (m, points)``, in float64
    and in float32 (the layout ``update_ms`` streams): the memory bandwidth bound of a
    full update in either precision.
``save_ms``, ``load_ms``, ``file_mb``
    The scene file (without cages) written and read, and its size.
``save_cage_ms``, ``load_cage_ms``, ``file_cage_mb``
    The same with the dragged cage around everyone (loads: at most :data:`FILE_REPEAT`
    runs): the file keeps the points' rest locations, and a load computes their
    coordinates.
``save_bare_ms``, ``save_cage_ratio``
    The same dragged scene saved without its cage, one save of each per round with
    ``save_cage_ms`` (the order alternating), and ``save_cage_ms / save_bare_ms``: the
    target of issue 13, a row (e) scene with a cage saves in at most 1.5x the time of
    the same scene without it.  Not ``save_ms``: that one is taken minutes earlier, on
    the scene before the drags, and a save's time follows the machine's state of the
    moment (the disk's flush, the freeing of the replaced file, the first touch of
    page-cache memory), so a ratio of the two compared two moments as much as two files.

Frames and updates are timed in one loop, one of each per round, so that they see
the same (shared, noisy) machine; the floors in a loop of their own after them.
``setup_ms`` (the cage build with its MVC) and ``begin_ms`` (the gesture set-up) are
measured once and are not targets.

The scene is :func:`crowdcage_app.scene.samples.table2` plus interactions, since the
paper's scenes had them: every other pair of side-by-side neighbours in every other
rank walk together, tied by one spatial (eq. 1) and one temporal (eq. 2) interaction
per second.
"""

from __future__ import annotations

import dataclasses
import gc
import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..edit.session import EditSession
from ..scene.fileformat import load_scene, save_scene
from ..scene.model import Scene, SpatialInteractions, TemporalInteractions
from ..scene.paths import interaction_coordinates
from ..scene.samples import TABLE2, table2
from ..solve.laplacian import LaplacianEditor
from ..solve.snapback import edge_ratios, polygon_edges
from ..threads import all_blas_threads

#: Most runs of the Laplacian baseline per row (each takes up to seconds).
LAPLACIAN_REPEAT = 5
#: The drag: the front vertices move forward by this fraction of the block's length.
STRETCH = 0.6
#: Drag frames before the measured ones (the editor's solver warms up on them).
WARMUP_FRAMES = 10


#: Most loads of the file with a cage (a load at row e computes 92 M coordinates).
FILE_REPEAT = 3

def median_ms(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn()`` in milliseconds over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def _once_ms(fn: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return (time.perf_counter() - start) * 1e3, out


def bench_scene(row: str) -> Scene:
    """Row ``row`` of Table 2 with side-by-side walkers tied by interactions.

    The block of :func:`~crowdcage_app.scene.samples.table2` has ranks of ``n_across``
    characters (``k`` and ``k + 1`` walk side by side when they are in one rank).  In
    every even rank the characters at even places are tied to their right
    neighbour, once a second (every 30 frames), spatially (eq. 1) and temporally
    (eq. 2, offset 0: they are in step).
    """
    scene = table2(row)
    n = scene.n_characters
    n_across = max(5, round(np.sqrt(n / 4)))      # as table2 lays the block out
    k = np.arange(n - 1)
    left = k[(k % n_across < n_across - 1) & (k % n_across % 2 == 0) & (k // n_across % 2 == 0)]
    frames = np.arange(0, int(np.diff(scene.offsets).min()), 30)
    a, i = np.repeat(left, len(frames)), np.tile(frames, len(left))
    b, j = a + 1, i.copy()
    c, d = interaction_coordinates(scene.points, scene.offsets, a, i, b, j)
    g = scene.times[scene.offsets[a] + i] - scene.times[scene.offsets[b] + j]
    scene.spatial = SpatialInteractions(a=a, i=i, b=b, j=j, c=c, d=d)
    scene.temporal = TemporalInteractions(a=a.copy(), i=i.copy(), b=b.copy(), j=j.copy(), g=g)
    return scene


def _box(scene: Scene, pad: float = 1.0) -> list[list[float]]:
    x0, y0, x1, y1 = scene.extent()
    return [[x0 - pad, y0 - pad], [x1 + pad, y0 - pad], [x1 + pad, y1 + pad], [x0 - pad, y1 + pad]]


def stretch_handles(scene: Scene, boundary: np.ndarray) -> tuple[list[dict], list[dict]]:
    """The paper's stretch of a cage around a walking block (+x).

    Returns
    -------
    handles, pins
        Script-form handles: the ``max(2, m // 8)`` vertices of largest x dragged by
        :data:`STRETCH` times the block's length along +x; as many of smallest x pinned.
    """
    m = len(boundary)
    count = max(2, m // 8)
    order = np.argsort(boundary[:, 0], kind="stable")
    x0, _, x1, _ = scene.extent()
    shift = STRETCH * (x1 - x0)
    handles = [{"vertex": int(v), "to": [float(boundary[v, 0] + shift), float(boundary[v, 1])]}
               for v in order[-count:]]
    pins = [{"vertex": int(v)} for v in order[:count]]
    return handles, pins


def _files(scene: Scene, row: str, repeat: int) -> dict:
    """``save_ms``, ``load_ms`` and ``file_mb``."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"table2_{row}.crowd"
        out = {"save_ms": median_ms(lambda: save_scene(scene, path), repeat),
               "load_ms": median_ms(lambda: load_scene(path), repeat),
               "file_mb": path.stat().st_size / 1e6}
    return out


def _cage_files(scene: Scene, row: str, repeat: int) -> dict:
    """``save_cage_ms`` and ``save_bare_ms`` timed in one loop, one save of each per
    round, so that both see the same machine (the order alternates: neither always
    follows the other's write); ``save_cage_ratio``; ``load_cage_ms`` (at most
    :data:`FILE_REPEAT` runs, each computes the coordinates) and ``file_cage_mb``."""
    bare = dataclasses.replace(scene, cages=[])
    with tempfile.TemporaryDirectory() as folder:
        caged_path = Path(folder) / f"table2_{row}_cage.crowd"
        bare_path = Path(folder) / f"table2_{row}.crowd"
        times: dict[str, list[float]] = {"cage": [], "bare": []}
        for k in range(repeat):
            pair = [("cage", scene, caged_path), ("bare", bare, bare_path)]
            for name, saved, path in (pair if k % 2 == 0 else pair[::-1]):
                start = time.perf_counter()
                save_scene(saved, path)
                times[name].append((time.perf_counter() - start) * 1e3)
        cage_ms, bare_ms = (statistics.median(times[name]) for name in ("cage", "bare"))
        out = {"save_cage_ms": cage_ms, "save_bare_ms": bare_ms,
               "save_cage_ratio": cage_ms / bare_ms,
               "load_cage_ms": median_ms(lambda: load_scene(caged_path),
                                         min(repeat, FILE_REPEAT)),
               "file_cage_mb": caged_path.stat().st_size / 1e6}
    return out


class _Floors:
    """Bare products of a random matrix the size of a gesture's ``(k, m)`` rows.

    ``floor``: row-major float64 ``(k, m) @ (m, 2)``; ``floor_t``, ``floor_t32``:
    transposed ``(2, m) @ (m, k)`` in float64 and float32.
    """

    def __init__(self, k: int, m: int) -> None:
        rng = np.random.default_rng(0)
        self._w = rng.random((k, m))
        self._w_t = np.ascontiguousarray(self._w.T)
        self._w_t32 = self._w_t.astype(np.float32)
        self._v = rng.random((m, 2))
        self._v_t = np.ascontiguousarray(self._v.T)
        self._v_t32 = self._v_t.astype(np.float32)

    def floor(self) -> np.ndarray:
        return self._w @ self._v

    def floor_t(self) -> np.ndarray:
        return self._v_t @ self._w_t

    def floor_t32(self) -> np.ndarray:
        return self._v_t32 @ self._w_t32


def _spatial(scene: Scene, m: int, repeat: int) -> tuple[dict, list, list, np.ndarray]:
    """Cage, drag frames, update products, floors and snapback; also the drag used.

    The frames and the update products are measured in one loop, one of each per
    round, so that both see the same machine; the floors (BLAS on every core) after.
    """
    session = EditSession(scene)
    setup_ms, cage_id = _once_ms(lambda: session.lasso(_box(scene), max_vertices=m))
    cage = session.cage(cage_id)
    boundary = cage.boundary.copy()
    handles, pins = stretch_handles(scene, boundary)
    begin_ms, gesture = _once_ms(lambda: session.begin_drag(cage_id, handles, pins))
    floors = _Floors(*gesture.enclosed.shape)
    start = gesture.dragged_start
    goal = np.array([h["to"] for h in handles])
    for k in range(1, WARMUP_FRAMES + 1):   # the first half of the drag
        gesture.solve(start + (goal - start) * (0.5 * k / WARMUP_FRAMES), bounded=False)
    names = ("solve", "frame", "update", "floor", "floor_t", "floor_t32")
    times: dict[str, list[float]] = {name: [] for name in names}
    for k in range(1, repeat + 1):          # mouse moves along the second half
        targets = start + (goal - start) * (0.5 + 0.5 * k / repeat)
        t0 = time.perf_counter()
        solved = gesture.solve(targets, bounded=False)
        t1 = time.perf_counter()
        gesture.values(solved)
        t2 = time.perf_counter()
        times["solve"].append((t1 - t0) * 1e3)
        times["frame"].append((t2 - t0) * 1e3)
        t0 = time.perf_counter()
        gesture.values(solved)
        times["update"].append((time.perf_counter() - t0) * 1e3)
    # After a multi-threaded product OpenBLAS's threads spin for a while, taking the
    # core the update's second thread needs (update 45 against 30 ms at row e when
    # the floors ran in the same rounds): the floors get a loop of their own.
    with all_blas_threads():
        for _ in range(repeat):
            for name, fn in (("floor", floors.floor), ("floor_t", floors.floor_t),
                             ("floor_t32", floors.floor_t32)):
                t0 = time.perf_counter()
                fn()
                times[name].append((time.perf_counter() - t0) * 1e3)
    dragged = gesture.solution.copy()
    del floors
    ratios = edge_ratios(dragged, boundary, polygon_edges(m))
    tau = session.params.edge_ratio

    def snap():
        gesture.solution = dragged.copy()
        return gesture.snapback(tau)

    snapback_ms = median_ms(snap, repeat)
    result = gesture.snap_result
    gesture.solution = dragged.copy()
    held_before = session.history.nbytes       # the lasso step: its cage is the scene's
    release_ms, _ = _once_ms(lambda: session.release(cage_id))
    undo_mb = (session.history.nbytes - held_before) / 2**20
    bounded = []
    for k in range(1, repeat + 1):          # the editor's frames: kept in range
        t0 = time.perf_counter()
        gesture.solve(start + (goal - start) * (0.5 + 0.5 * k / repeat))
        bounded.append((time.perf_counter() - t0) * 1e3)
    out = {"setup_ms": setup_ms, "begin_ms": begin_ms,
           "bounded_solve_ms": statistics.median(bounded), "undo_mb_per_drag": undo_mb}
    out.update({f"{name}_ms": statistics.median(values) for name, values in times.items()})
    out.update({"snapback_ms": snapback_ms,
                "release_ms": release_ms, "snapback_method": result.method,
                "dragged_edge_ratio_max": float(ratios.max()),
                "snapped_edge_ratio_range": [result.ratio_min, result.ratio_max]})
    return out, handles, pins, boundary


def _temporal(scene: Scene, m: int, repeat: int) -> dict:
    """A temporal cage over the middle half of every track, dragged beyond the range."""
    session = EditSession(scene)
    t0, t1 = float(scene.times.min()), float(scene.times.max())
    lo, hi = t0 + 0.25 * (t1 - t0), t0 + 0.75 * (t1 - t0)
    n = scene.n_characters
    cage_id = session.lasso([[lo, -0.5], [hi, -0.5], [hi, n - 0.5], [lo, n - 0.5]],
                            space="temporal", max_vertices=m)
    cage = session.cage(cage_id)
    boundary = cage.boundary
    # The latest vertex of the lower half goes forward by the cage's duration, the two
    # earliest are pinned: the edges at the dragged vertex tilt or stretch beyond the
    # interval range, so the QP has work.
    lower = np.flatnonzero(boundary[:, 1] < np.median(boundary[:, 1]))
    latest = int(lower[np.argmax(boundary[lower, 0])])
    handles = [{"vertex": latest, "to": [float(boundary[latest, 0] + np.ptp(boundary[:, 0])),
                                         float(boundary[latest, 1])]}]
    earliest = np.argsort(boundary[:, 0], kind="stable")[:2]
    gesture = session.begin_drag(cage_id, handles, [{"vertex": int(v)} for v in earliest])
    # The paper's bare drag: the editor's frames keep the range, so its release has
    # nothing to do.
    gesture.solve(np.array([h["to"] for h in handles]), bounded=False)
    dragged = gesture.solution.copy()
    tau = session.params.interval_ratio

    def snap():
        gesture.solution = dragged.copy()
        return gesture.snapback(tau)

    cold_ms, _ = _once_ms(snap)
    qp = []

    def warm():
        snap()
        qp.append(gesture.snap_result.qp_seconds * 1e3)

    warm_ms = median_ms(warm, repeat)
    return {"temporal_cage_vertices": len(boundary), "temporal_points": len(cage.point_indices),
            "temporal_snapback_ms": warm_ms, "temporal_snapback_cold_ms": cold_ms,
            "temporal_qp_ms": statistics.median(qp),
            "temporal_snapback_method": gesture.snap_result.method}


def _laplacian(scene: Scene, handles: list, pins: list, boundary: np.ndarray,
               repeat: int) -> dict:
    """Kim et al. 2009 on every path point, with the cage drag's handles."""
    vertices = [h["vertex"] for h in handles] + [p["vertex"] for p in pins]
    shift = [np.subtract(h["to"], boundary[h["vertex"]]) for h in handles] + [np.zeros(2)] * len(pins)
    nearest = np.array([int(np.argmin(((scene.points - boundary[v]) ** 2).sum(axis=1)))
                        for v in vertices])
    targets = scene.points[nearest] + np.array(shift)
    inter = scene.spatial
    setup_ms, editor = _once_ms(lambda: LaplacianEditor(
        scene.points, scene.offsets, nearest,
        interactions=(inter.a, inter.i, inter.b, inter.j, inter.c, inter.d)))
    count = min(repeat, LAPLACIAN_REPEAT)
    laplacian_ms = median_ms(lambda: editor.solve(targets), count)
    prefactored_ms = median_ms(lambda: editor.solve(targets, prefactored=True), count)
    result = editor.solve(targets, prefactored=True)
    return {"laplacian_ms": laplacian_ms, "laplacian_prefactored_ms": prefactored_ms,
            "laplacian_setup_ms": setup_ms, "laplacian_repeat": count,
            "laplacian_unknowns": 2 * editor.n, "laplacian_factor_nnz": result.factor_nnz}


def bench_row(row: str, repeat: int) -> dict:
    """Every figure of row ``row`` (module docstring), medians over ``repeat`` runs.

    Raises
    ------
    ValueError
        ``row`` is not a row of :data:`~crowdcage_app.scene.samples.TABLE2`, or
        ``repeat < 1``.
    """
    if row not in TABLE2:
        raise ValueError(f"Table 2 has rows {', '.join(TABLE2)}, not {row!r}")
    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, got {repeat}")
    build_ms, scene = _once_ms(lambda: bench_scene(row))
    m = TABLE2[row]["cage_vertices"]
    result = {"row": row, "characters": scene.n_characters, "points": scene.n_points,
              "cage_vertices": m, "interactions": len(scene.spatial), "repeat": repeat,
              "build_ms": build_ms}
    result.update(_files(scene, row, repeat))
    gc.collect()
    result.update(_temporal(scene.copy(), m, repeat))
    gc.collect()
    rest = scene.copy()
    spatial, handles, pins, boundary = _spatial(scene, m, repeat)
    result.update(spatial)
    result.update(_cage_files(scene, row, repeat))   # the dragged cage
    del scene
    gc.collect()
    result.update(_laplacian(rest, handles, pins, boundary, repeat))
    return result
