"""A long editing session on one Table 2 row: many drags and releases, memory watched.

``crowdcage-bench --session N --rows d`` puts one cage around everyone (as
:func:`~crowdcage_app.bench.rows.bench_row` does) and plays ``N`` drag gestures through
:class:`~crowdcage_app.edit.session.EditSession`, each ten mouse moves and a release,
alternating a small move of the front of the block out and back so that the cage
stays in range.  The undo history keeps its default budget (200 steps, 1 GB).

Figures: ``peak_rss_mb`` after the first gesture and after all of them (the process's
high-water mark, ``ru_maxrss``), their difference ``growth_mb``, ``rss_mb`` at the end,
``history_mb`` and ``history_steps`` held, and ``gesture_ms`` (median wall time of one
drag + release).  Target (issue 13): after 1,000 gestures on row (d) the peak is within
1.5 GB of the first gesture's.
"""

from __future__ import annotations

import gc
import resource
import statistics
import time

import numpy as np

from ..edit.session import EditSession
from .rows import _box, bench_scene, stretch_handles

#: The peak may grow this much over a session (MB), issue 13.
GROWTH_LIMIT_MB = 1536.0
#: The front of the block moves this fraction of the stretch of ``bench_row``.
STEP = 0.05


def _peak_mb() -> float:
    """The process's peak resident memory so far (Linux reports KB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


def long_session(row: str, gestures: int, progress=None) -> dict:
    """``gestures`` drags + releases on row ``row``; the figures of the module docstring.

    ``progress(done, total)`` after each gesture when given.
    """
    scene = bench_scene(row)
    session = EditSession(scene)
    cage_id = session.lasso(_box(scene), max_vertices=40)
    handles, pins = stretch_handles(scene, session.cage(cage_id).boundary)
    start = np.array([session.cage(cage_id).current_boundary[h["vertex"]] for h in handles])
    full = np.array([h["to"] for h in handles]) - start
    times, first_peak = [], None
    for k in range(gestures):
        # Out and back again: the cage never drifts out of its range.
        boundary = session.cage(cage_id).current_boundary
        sign = 1.0 if k % 2 == 0 else -1.0
        moved = [{"vertex": h["vertex"], "to": (boundary[h["vertex"]] + sign * STEP * d).tolist()}
                 for h, d in zip(handles, full)]
        t0 = time.perf_counter()
        session.drag(cage_id, moved, pins)
        session.release(cage_id)
        times.append((time.perf_counter() - t0) * 1e3)
        if first_peak is None:
            gc.collect()
            first_peak = _peak_mb()
        if progress is not None:
            progress(k + 1, gestures)
    gc.collect()
    peak = _peak_mb()
    return {"row": row, "gestures": gestures, "gesture_ms": statistics.median(times),
            "first_peak_rss_mb": first_peak, "peak_rss_mb": peak,
            "growth_mb": peak - first_peak, "rss_mb": _rss_mb(),
            "history_mb": session.history.nbytes / 2**20,
            "history_steps": len(session.history.labels()),
            "history_trimmed": session.history.trimmed}


def session_target(figures: dict) -> dict:
    """The growth target of a session on row (d) with at least 1,000 gestures."""
    value = figures["growth_mb"]
    return {"row": figures["row"], "target": f"peak growth over {figures['gestures']} "
                                             f"gestures <= {GROWTH_LIMIT_MB:.0f} MB",
            "value": value, "limit": GROWTH_LIMIT_MB, "ratio": value / GROWTH_LIMIT_MB,
            "met": bool(value <= GROWTH_LIMIT_MB)}
