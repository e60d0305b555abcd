"""The measurements of one Table 2 row (section 7 of the paper), headless.

:func:`bench_row` builds the row's scene (:func:`bench_scene`), puts ONE spatial cage
with the row's number of boundary vertices around everyone and stretches it as the
paper did ("We stretched the cages to make the system perform the full operation of
solving ARAP, matrix-vector multiplication, and solving snapback"): the boundary
vertices at the front of the walking block (largest x) are dragged forward by 60 %
of the block's length, the ones at its rear are pinned, so the edges next to the
dragged end stretch far beyond the ratio 2 and snapback has real work.  Figures, in
milliseconds, each the median over ``repeat`` runs in this process:

``lasso_ms``
    The lasso of everyone (``EditSession.lasso`` around the whole block, once): the
    selection, the cage's outline and mesh, its mean value coordinates and padding.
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
    full update in either precision.  One matrix at a time, after the scene is dropped
    (at row f each float64 one is 7 GiB).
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

``peak_rss_mb``
    The process's peak resident memory (MiB) while the row is edited: the scene built,
    the lasso of everyone, and the drag (``begin_drag``, the frames, the updates, the
    snapbacks, the release and the editor's frames); ``build_peak_rss_mb``,
    ``lasso_peak_rss_mb`` and ``drag_peak_rss_mb`` are the three steps' own peaks
    (:mod:`crowdcage_app.bench.memory` sets the peak back before each, so an earlier,
    larger row does not count).  ``start_rss_mb`` is what the process held when the row
    began; ``bench_peak_rss_mb`` the peak over the whole row, the benchmark's own work
    too (the scene copies of the temporal and Laplacian figures, the file round trips,
    the floors' matrices, the Laplacian's factors), and ``peak_rss_by_step_mb`` the
    peak of each step.

Frames and updates are timed in one loop, one of each per round, so that they see
the same (shared, noisy) machine; the floors in a loop of their own later.
``lasso_ms`` and ``begin_ms`` (the gesture set-up) are measured once.  The rows of
:data:`SKIPPED` leave out the figures it names (row f: the temporal ones and the
Laplacian baseline); the result's ``skipped`` lists them.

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
from .memory import Peaks

#: Most runs of the Laplacian baseline per row (each takes up to seconds).
LAPLACIAN_REPEAT = 5
#: Figures a row leaves out (``"temporal"``, ``"laplacian"``).  Row f (issue 16, 23 M
#: points) has neither: the Laplacian baseline is at row e already the slowest figure
#: (16-18 s a run) and f has ten times its 4.6 M unknowns; the temporal cage over the
#: middle half of every track peaks at 3.5 GB in its set-up at row e, twice the
#: spatial drag (some 35 GB at f), and its lasso alone takes about 2 minutes at f.
SKIPPED: dict[str, tuple[str, ...]] = {"f": ("temporal", "laplacian")}
#: The steps of ``peak_rss_mb``: what editing the row holds, not the benchmark's own work.
EDIT_STEPS = ("build", "lasso", "drag")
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


def _cage_saves(scene: Scene, row: str, repeat: int, folder: Path) -> dict:
    """``save_cage_ms`` and ``save_bare_ms`` timed in one loop, one save of each per
    round, so that both see the same machine (the order alternates: neither always
    follows the other's write); ``save_cage_ratio`` and ``file_cage_mb``.  The file with
    the cage stays in ``folder`` for :func:`_cage_loads`."""
    bare = dataclasses.replace(scene, cages=[])
    caged_path, bare_path = _cage_file(folder, row), folder / f"table2_{row}.crowd"
    times: dict[str, list[float]] = {"cage": [], "bare": []}
    for k in range(repeat):
        pair = [("cage", scene, caged_path), ("bare", bare, bare_path)]
        for name, saved, path in (pair if k % 2 == 0 else pair[::-1]):
            start = time.perf_counter()
            save_scene(saved, path)
            times[name].append((time.perf_counter() - start) * 1e3)
    cage_ms, bare_ms = (statistics.median(times[name]) for name in ("cage", "bare"))
    return {"save_cage_ms": cage_ms, "save_bare_ms": bare_ms,
            "save_cage_ratio": cage_ms / bare_ms,
            "file_cage_mb": caged_path.stat().st_size / 1e6}


def _cage_loads(row: str, repeat: int, folder: Path) -> dict:
    """``load_cage_ms``: at most :data:`FILE_REPEAT` loads of the file with the cage (each
    computes the coordinates), made once the scene it was saved from is gone (at row f
    the two would hold 2 x 7 GiB of coordinates)."""
    return {"load_cage_ms": median_ms(lambda: load_scene(_cage_file(folder, row)),
                                      min(repeat, FILE_REPEAT))}


def _cage_file(folder: Path, row: str) -> Path:
    return folder / f"table2_{row}_cage.crowd"


def _floors(k: int, m: int, repeat: int) -> dict:
    """``floor_ms``, ``floor_t_ms`` and ``floor_t32_ms``: bare products of random
    matrices the size of a gesture's ``(k, m)`` rows, with BLAS on every core.

    ``floor``: row-major float64 ``(k, m) @ (m, 2)``; ``floor_t``, ``floor_t32``:
    transposed ``(2, m) @ (m, k)`` in float64 and float32.  One matrix at a time, made
    in its own type and layout (at row f the float64 ones are 7 GiB each).
    """
    rng = np.random.default_rng(0)
    v = rng.random((m, 2))
    cases = (("floor", lambda: rng.random((k, m)), v),
             ("floor_t", lambda: rng.random((m, k)), np.ascontiguousarray(v.T)),
             ("floor_t32", lambda: rng.random((m, k), dtype=np.float32),
              np.ascontiguousarray(v.T, dtype=np.float32)))
    out = {}
    # After a multi-threaded product OpenBLAS's threads spin for a while, taking the
    # core the update's second thread needs (update 45 against 30 ms at row e when
    # the floors ran in the same rounds as the frames): the floors are timed apart.
    with all_blas_threads():
        for name, make, vector in cases:
            w = make()
            left, right = (w, vector) if name == "floor" else (vector, w)
            out[f"{name}_ms"] = median_ms(lambda a=left, b=right: a @ b, repeat)
            del w, left, right
    return out


def _spatial(scene: Scene, m: int, repeat: int, memory: Peaks
             ) -> tuple[dict, list, list, np.ndarray]:
    """Lasso, drag frames, update products and snapback; also the drag used.

    The frames and the update products are measured in one loop, one of each per
    round, so that both see the same machine.  ``memory`` gets the peaks of the
    ``lasso`` and of the ``drag`` (from ``begin_drag`` to the editor's frames).
    """
    session = EditSession(scene)
    with memory.step("lasso"):
        lasso_ms, cage_id = _once_ms(lambda: session.lasso(_box(scene), max_vertices=m))
    cage = session.cage(cage_id)
    boundary = cage.boundary.copy()
    handles, pins = stretch_handles(scene, boundary)
    with memory.step("drag"):
        out = _drag(session, cage_id, handles, pins, boundary, repeat)
    out["lasso_ms"] = lasso_ms
    return out, handles, pins, boundary


def _drag(session: EditSession, cage_id: str, handles: list, pins: list,
          boundary: np.ndarray, repeat: int) -> dict:
    """The figures of :func:`_spatial` after the lasso."""
    m = len(boundary)
    begin_ms, gesture = _once_ms(lambda: session.begin_drag(cage_id, handles, pins))
    start = gesture.dragged_start
    goal = np.array([h["to"] for h in handles])
    for k in range(1, WARMUP_FRAMES + 1):   # the first half of the drag
        gesture.solve(start + (goal - start) * (0.5 * k / WARMUP_FRAMES), bounded=False)
    names = ("solve", "frame", "update")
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
    dragged = gesture.solution.copy()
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
    out = {"begin_ms": begin_ms, "enclosed_points": gesture.enclosed.shape[0],
           "bounded_solve_ms": statistics.median(bounded), "undo_mb_per_drag": undo_mb}
    out.update({f"{name}_ms": statistics.median(values) for name, values in times.items()})
    out.update({"snapback_ms": snapback_ms,
                "release_ms": release_ms, "snapback_method": result.method,
                "dragged_edge_ratio_max": float(ratios.max()),
                "snapped_edge_ratio_range": [result.ratio_min, result.ratio_max]})
    return out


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

    The order: the scene, its files, the temporal cage (on a copy), the lasso and the
    drag, the saves of the dragged scene; then, with that scene dropped, the loads of
    its file, the floors and the Laplacian baseline (on the scene built again).  The
    temporal figures and the Laplacian are left out on the rows :data:`SKIPPED` says.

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
    gc.collect()
    memory = Peaks()
    with memory.step("build"):
        build_ms, scene = _once_ms(lambda: bench_scene(row))
    m = TABLE2[row]["cage_vertices"]
    result = {"row": row, "characters": scene.n_characters, "points": scene.n_points,
              "cage_vertices": m, "interactions": len(scene.spatial), "repeat": repeat,
              "build_ms": build_ms, "skipped": list(SKIPPED.get(row, ()))}
    with memory.step("files"):
        result.update(_files(scene, row, repeat))
    gc.collect()
    if "temporal" not in result["skipped"]:
        with memory.step("temporal"):
            result.update(_temporal(scene.copy(), m, repeat))
        gc.collect()
    spatial, handles, pins, boundary = _spatial(scene, m, repeat, memory)
    result.update(spatial)
    gc.collect()
    with tempfile.TemporaryDirectory() as folder:
        with memory.step("cage_saves"):
            result.update(_cage_saves(scene, row, repeat, Path(folder)))  # the dragged cage
        del scene
        gc.collect()
        with memory.step("cage_loads"):
            result.update(_cage_loads(row, repeat, Path(folder)))
    gc.collect()
    with memory.step("floors"):
        result.update(_floors(result["enclosed_points"], m, repeat))
    if "laplacian" not in result["skipped"]:
        with memory.step("laplacian"):
            result.update(_laplacian(bench_scene(row), handles, pins, boundary, repeat))
    steps = memory.steps
    result.update({"peak_rss_mb": max(steps[name] for name in EDIT_STEPS),
                   **{f"{name}_peak_rss_mb": steps[name] for name in EDIT_STEPS},
                   "start_rss_mb": memory.start_mb, "bench_peak_rss_mb": memory.overall,
                   "peak_rss_by_step_mb": dict(steps), "peak_rss_exact": memory.exact})
    return result
