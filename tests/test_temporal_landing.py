"""Temporal drags land (issue 14): the frame under a point handle reaches its target,
pins hold, tracks that nobody touched do not move more than the dragged one, every
frame keeps the interval range and time order, and the release keeps the last frame.

The issue's test crowd is a block of 80 walkers (5 x 16, 30 s at 10 fps, no
interactions) with the tracks sorted by id; the other cases are the sample with
synchronised hops and the real zara01 crowd.  The paper's formulation stays as the
``paper`` drag model and is measured on the same cases.
"""

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SAMPLE_SCENES, TRAJECTORIES
from crowdcage_app.edit.frame_bounds import landing_summary
from crowdcage_app.edit.handles import EditError
from crowdcage_app.edit.quality import time_monotonic
from crowdcage_app.edit.script import run_script
from crowdcage_app.edit.session import EditSession
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import Scene


def block(n_across=5, ranks=16, seconds=30.0, fps=10.0) -> Scene:
    """Walkers 1.2 m apart in file and 1 m abreast, 1.3 m/s along +x."""
    n, frames = n_across * ranks, int(seconds * fps) + 1
    t = np.arange(frames) / fps
    points = np.concatenate([np.c_[-1.2 * (c // n_across) + 1.3 * t, np.full(frames, c % n_across)]
                             for c in range(n)])
    return Scene(names=[f"w{c}" for c in range(n)], ids=np.arange(n, dtype=np.int64),
                 fps=np.full(n, fps), offsets=np.arange(n + 1, dtype=np.int64) * frames,
                 points=points, times=np.tile(t, n))


def band(t0, t1, r0, r1):
    """A temporal lasso over times t0..t1 and track rows r0..r1."""
    return [[t0, r0 - 0.5], [t1, r0 - 0.5], [t1, r1 + 0.5], [t0, r1 + 0.5]]


def scene_of(name):
    if name.startswith("block"):
        return block()
    if name.startswith("hopping"):
        return load_scene(SAMPLE_SCENES / "hopping.crowd")
    return import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt").scene


def case(name):
    """``(lasso, handle, target, pins)`` of a case, in (seconds, rows)."""
    if name == "block":
        return band(5, 25, 0, 79), (15.0, 40.0), (18.0, 40.0), [(6.0, 40.0), (24.0, 40.0)]
    if name == "block thin":
        return band(5, 25, 38, 42), (15.0, 40.0), (18.0, 40.0), []
    if name.startswith("hopping"):
        hop = load_scene(SAMPLE_SCENES / "hopping.crowd")
        t0, t1, n = float(hop.times.min()), float(hop.times.max()), hop.n_characters
        mid, row = (t0 + t1) / 2, float(n // 2)
        pins = [(mid - 4, row), (mid + 4, row)] if name.endswith("pins") else []
        return band(t0 - 1, t1 + 1, 0, n - 1), (mid, row), (mid + 2, row), pins
    pins = [(204.0, 75.0), (220.0, 75.0)] if name.endswith("pins") else []
    return band(170, 230, 60, 90), (212.0, 75.0), (214.0, 75.0), pins


CASES = ["block", "block thin", "hopping", "hopping pins", "zara01", "zara01 pins"]


@dataclass
class Figures:
    asked: float        # seconds the handle was dragged
    moved: float        # how far the frame under the handle moved
    edge: float         # largest move on the cage's top and bottom tracks
    anywhere: float     # largest move of any frame
    pin: float          # largest move of a frame under a pin
    preview_kept: bool  # the release kept the last drag frame bit for bit
    monotonic: bool
    report: dict


def frame_time(scene, times, row, t):
    """The time now of the frame that was at time ``t`` on the track at ``row``."""
    c = int(np.flatnonzero(scene.track_rows == row)[0])
    o, e = scene.offsets[c], scene.offsets[c + 1]
    return float(np.interp(t, scene.times[o:e], times[o:e]))


def drag(name, model="landing", frames=10) -> Figures:
    scene = scene_of(name)
    lasso, handle, target, pins = case(name)
    session = EditSession(scene.copy())
    cage_id = session.lasso(lasso, space="temporal")
    enclosed = np.searchsorted(scene.offsets, session.cage(cage_id).point_indices, side="right") - 1
    rows = scene.track_rows[np.unique(enclosed)]
    session.drag(cage_id, [{"point": list(handle), "to": list(target)}],
                 pins=[{"point": list(p)} for p in pins], frames=frames, model=model)
    dragged = session.scene.times.copy()
    report = session.release(cage_id)
    times = session.scene.times
    move = np.abs(times - scene.times)
    per_track = np.maximum.reduceat(move, scene.offsets[:-1])
    edge_tracks = np.isin(scene.track_rows, [rows.min(), rows.max()])
    return Figures(
        asked=target[0] - handle[0],
        moved=frame_time(scene, times, handle[1], handle[0]) - handle[0],
        edge=float(per_track[edge_tracks].max()), anywhere=float(move.max()),
        pin=max([abs(frame_time(scene, times, r, t) - t) for t, r in pins], default=0.0),
        preview_kept=bool(np.array_equal(dragged, times)), monotonic=time_monotonic(session.scene),
        report=report)


@pytest.mark.parametrize("name", CASES)
def test_the_dragged_frame_lands_and_nothing_moves_more(name):
    f = drag(name)
    assert abs(f.moved - f.asked) <= 0.02 * f.asked, f
    assert f.pin <= 1e-6
    assert f.anywhere <= 1.05 * f.moved and f.edge <= 1.05 * f.moved
    assert f.monotonic and f.preview_kept
    assert f.report["method"] == "unchanged" and f.report["landing"]["limit"] is None
    lo, hi = f.report["interval_ratio_range"]
    assert 0.3 - 1e-9 <= lo and hi <= 3.0 + 1e-9
    assert landing_summary(f.report) == f"drag: landed ({f.asked:.2f} s)"


def test_between_pins_only_the_tracks_near_the_handle_move():
    f = drag("block")
    assert f.edge <= 1e-9                    # the top and bottom tracks keep their times
    scene = block()
    lasso, handle, target, pins = case("block")
    session = EditSession(scene.copy())
    cage_id = session.lasso(lasso, space="temporal")
    session.drag(cage_id, [{"point": list(handle), "to": list(target)}],
                 pins=[{"point": list(p)} for p in pins])
    session.release(cage_id)
    moved = np.flatnonzero(np.maximum.reduceat(np.abs(session.scene.times - scene.times),
                                               scene.offsets[:-1]) > 1e-6)
    # The handle's bump reaches 0.9 of its distance to the boundary (10 s), 9 s, and a
    # row counts as ROW_SECONDS = 4 s: 2.25 rows either side.
    assert moved.min() == 38 and moved.max() == 42


def test_the_paper_model_is_kept_and_measured_as_the_issue_found_it():
    block_paper, thin_paper = drag("block", "paper"), drag("block thin", "paper")
    # The issue's figures: +0.73 s at the handle, +5.1 s on untouched tracks; +2.2 of 3.
    assert block_paper.moved == pytest.approx(0.73, abs=0.01)
    assert block_paper.edge > 5.0 and not block_paper.preview_kept
    assert thin_paper.moved == pytest.approx(2.22, abs=0.01)
    assert block_paper.report["model"] == "paper"
    assert "paper drag model" in landing_summary(block_paper.report)
    assert drag("block").report["model"] == "landing"


def test_a_drag_past_a_pin_is_held_and_the_release_keeps_the_held_frame():
    scene = block()
    lasso, handle, _, pins = case("block")
    session = EditSession(scene.copy())
    cage_id = session.lasso(lasso, space="temporal")
    session.drag(cage_id, [{"point": list(handle), "to": [27.0, 40.0]}],
                 pins=[{"point": list(p)} for p in pins])
    dragged = session.scene.times.copy()
    report = session.release(cage_id)
    landing = report["landing"]
    assert landing["limit"] in ("time order", "interval ratio")
    assert 0.1 < landing["fraction"] < 0.98
    assert report["method"] == "unchanged" and np.array_equal(dragged, session.scene.times)
    assert time_monotonic(session.scene)
    assert landing_summary(report).startswith(f"drag: held at {landing['fraction']:.0%} of 12.00 s")


def test_the_model_is_a_drag_field_of_scripts_and_nonsense_is_refused(tmp_path):
    lasso, handle, target, pins = case("block thin")
    ops = [{"op": "lasso", "id": "t", "space": "temporal", "polygon": lasso},
           {"op": "drag", "cage": "t", "handles": [{"point": list(handle), "to": list(target)}],
            "model": "paper"},
           {"op": "release", "cage": "t"}]
    session = EditSession(block())
    report = run_script(session, ops)
    assert report[-1]["result"]["model"] == "paper"
    times = session.scene.times.copy()
    with pytest.raises(EditError, match="drag model must be one of landing, paper, got 'soft'"):
        session.begin_drag("t", [{"point": list(handle), "to": list(target)}], model="soft")
    assert np.array_equal(times, session.scene.times)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(shift=st.floats(-8.0, 8.0), at=st.floats(8.0, 22.0), row=st.integers(2, 77),
       pin=st.floats(-6.0, 6.0))
def test_random_drags_never_reverse_time_nor_move_a_pin(shift, at, row, pin):
    scene = block()
    session = EditSession(scene.copy())
    cage_id = session.lasso(band(5, 25, 0, 79), space="temporal")
    pin_at = (float(np.clip(at + pin, 5.5, 24.5)), float(row))
    if abs(pin_at[0] - at) < 0.5:
        pin_at = (at + 0.5 if at < 20 else at - 0.5, float(row))
    dragged = {"point": [at, float(row)], "to": [at + shift, float(row)]}
    session.drag(cage_id, [dragged], pins=[{"point": list(pin_at)}])
    preview = session.scene.times.copy()
    report = session.release(cage_id)
    assert time_monotonic(session.scene)
    assert np.array_equal(preview, session.scene.times)
    assert abs(frame_time(scene, session.scene.times, row, pin_at[0]) - pin_at[0]) <= 1e-6
    lo, hi = report["interval_ratio_range"]
    assert 0.3 - 1e-9 <= lo and hi <= 3.0 + 1e-9


def test_figures_of_the_readme():
    """The README's table (``pytest tests/test_temporal_landing.py -k figures -s``)."""
    print("\n| case | model | handle got | top / bottom tracks | largest move | release |")
    print("|---|---|---|---|---|---|")
    for name in CASES:
        for model in ("landing", "paper"):
            f = drag(name, model)
            print(f"| {name} | {model} | {f.moved:+.2f} of {f.asked:+.2f} s | {f.edge:.2f} s | "
                  f"{f.anywhere:.2f} s | {f.report['method']} |")
            if model == "landing":
                assert abs(f.moved - f.asked) <= 0.02 * f.asked
