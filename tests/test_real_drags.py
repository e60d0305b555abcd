"""Drags on real crowds whose lassos cut groups (issue 18): bounded, honest frames.

zara01, zara02 and students003 with their groups, for each of ``keep``, ``relax`` and
``carry``.  The zara02 case is the issue's own: a lasso over [-6, 2] x [-8, 0], a point
handle at (-2, -4) dragged to (-1, -3), pins at (-5, -4) and (1, -4).  Every drag frame
must keep the boundary edges and every enclosed path segment in the ratio range (a
shuffling step counts as a quarter of the median step), move
no enclosed point more than 1.5 times the handle, and be what the release keeps.
"""

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import TRAJECTORIES
from crowdcage_app.edit.quality import spatial_residuals
from crowdcage_app.edit.script import ScriptError, check_script, run_script
from crowdcage_app.edit.session import EditSession
from crowdcage_app.edit.frame_bounds import landing_summary, signed_areas
from crowdcage_app.edit.handles import EditError
from crowdcage_app.geometry.cage_build import CageError
from crowdcage_app.geometry.mvc import mean_value_coordinates
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.importers import import_trajectories
from crowdcage_app.scene.model import records_equal
from crowdcage_app.solve.cage_terms import cut_interactions
from crowdcage_app.solve.snapback import edge_ratios, polygon_edges

RANGE = (0.5, 2.0)


def box(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


# name -> (file, groups file, lasso, handle, target, pins)
CASES = {
    "zara02": ("ucy_zara02/obsmat.txt", None, box(-6, -8, 2, 0), (-2.0, -4.0), (-1.0, -3.0),
               [(-5.0, -4.0), (1.0, -4.0)]),
    "zara01": ("ucy_zara01/obsmat.txt", None, box(-4, 5, 4, 14), (0.0, 9.5), (0.5, 10.0),
               [(-2.0, 9.5), (2.0, 9.5)]),
    "students003": ("ucy_univ/students03_obsmat.txt", "ucy_univ/students03_groups.txt",
                    box(-4, -4, 4, 4), (0.0, 0.0), (1.0, 0.5), [(-2.5, 0.0), (2.5, 0.0)]),
}


@pytest.fixture(scope="module")
def scenes():
    cache = {}

    def get(name):
        if name not in cache:
            source, groups = CASES[name][:2]
            cache[name] = import_trajectories(
                TRAJECTORIES / source, groups=TRAJECTORIES / groups if groups else None).scene
        return copy.deepcopy(cache[name])
    return get


def path_segments(scene, index):
    """Consecutive enclosed points of one path: ``(a, b)`` global indices."""
    owner = np.searchsorted(scene.offsets, index, side="right") - 1
    pair = (index[1:] == index[:-1] + 1) & (owner[1:] == owner[:-1])
    return index[:-1][pair], index[1:][pair]


def triangles_with_points(cage, points):
    """Mask of the cage's rest triangles holding any of ``points`` (barycentric test)."""
    v = cage.vertices[cage.triangles]                       # (t, 3, 2)
    hit = np.zeros(len(v), dtype=bool)
    for t, (a, b, c) in enumerate(v):
        m = np.array([b - a, c - a]).T
        lam = np.linalg.solve(m, (points - a).T)
        hit[t] = ((lam >= -1e-12).all(axis=0) & (lam.sum(axis=0) <= 1 + 1e-12)).any()
    return hit


def point_at(point, before, after):
    """Where a point inside a cage goes when its boundary goes from ``before`` to ``after``."""
    return (mean_value_coordinates(np.array([point]), before) @ after)[0]


def drag_frames(session, cage_id, handle, target, pins, frames=10):
    """The drag as the editor plays it; returns the gesture and every frame's boundary."""
    gesture = session.begin_drag(cage_id, [{"point": list(handle), "to": list(target)}],
                                 [{"point": list(p)} for p in pins])
    start, goal = np.array(handle), np.array(target)
    shown = [gesture.solve(start + (goal - start) * (k / frames)) for k in range(1, frames + 1)]
    return gesture, shown


@pytest.mark.parametrize("mode", ["keep", "relax", "carry"])
@pytest.mark.parametrize("name", list(CASES))
def test_every_frame_is_bounded_and_the_release_keeps_the_last(scenes, name, mode):
    scene = scenes(name)
    _, _, polygon, handle, target, pins = CASES[name]
    session = EditSession(scene)
    cage_id = session.lasso(polygon, boundary_interactions=mode)
    cage = session.cage(cage_id)
    before = scene.points.copy()
    a, b = path_segments(scene, cage.point_indices)
    rest = np.hypot(*(before[b] - before[a]).T)
    a, b, rest = a[rest > 0], b[rest > 0], rest[rest > 0]
    position = {g: k for k, g in enumerate(cage.point_indices)}
    ia, ib = [position[g] for g in a], [position[g] for g in b]
    gesture, shown = drag_frames(session, cage_id, handle, target, pins)
    with_paths = triangles_with_points(cage, cage.mvc @ cage.boundary)
    for boundary in shown:
        ratios = edge_ratios(boundary, cage.boundary, polygon_edges(len(cage.boundary)))
        assert RANGE[0] - 1e-5 <= ratios.min() and ratios.max() <= RANGE[1] + 1e-5
        values = gesture.values(boundary)
        # Ratios to the length, or for shuffling steps to a quarter of the median step.
        stretch = 1 + (np.hypot(*(values[ib] - values[ia]).T) - rest) / np.maximum(
            rest, 0.25 * np.median(rest))
        assert RANGE[0] - 1e-4 <= stretch.min() and stretch.max() <= RANGE[1] + 1e-4
        moved = np.linalg.norm(gesture.follow([handle], boundary)[0] - handle)
        assert np.hypot(*(values - gesture.values_now).T).max() <= 1.5 * moved + 1e-6
        assert (signed_areas(gesture.mesh(boundary), cage.triangles)[with_paths] > 0).all()
    last = gesture.values(shown[-1])
    session.apply_drag(gesture, shown[-1])
    report = session.release(cage_id)
    # The release keeps the last frame: what the animator saw is the result.
    assert report["method"] == "unchanged"
    np.testing.assert_array_equal(scene.points[cage.point_indices], last)
    after = session.cage(cage_id).current_boundary
    np.testing.assert_array_equal(after, shown[-1][:len(after)])
    for pin in pins:
        assert np.linalg.norm(gesture.follow([pin], shown[-1])[0] - pin) < 1e-6
    reached = gesture.follow([handle], shown[-1])[0]
    if gesture.controls is None:    # the paper's map: mean value coordinates alone
        np.testing.assert_allclose(reached, point_at(handle, cage.boundary, after), atol=1e-9)
    landing = report["landing"]
    asked = np.linalg.norm(np.subtract(target, handle))
    assert landing["asked_m"] == pytest.approx(asked)
    assert landing["missed_m"] == pytest.approx(np.linalg.norm(reached - target), abs=1e-6)
    assert (landing["limit"] is None) == (landing["missed_m"] <= 0.02 * asked)
    assert report["boundary_interactions"] == mode
    if mode == "relax":
        changed = spatial_residuals(scene.points, scene.offsets, scene.spatial) != \
            spatial_residuals(before, scene.offsets, scene.spatial)
        assert set(report["relaxed_changed"]) <= set(gesture.relaxed)
        assert set(report["relaxed_changed"]) <= set(np.flatnonzero(changed))
        assert report["relaxed_interactions"] == len(gesture.relaxed) > 0
    else:
        assert landing["held_by"]["count"] == len(gesture.held_by)
    assert landing_summary(report).startswith(
        "drag: landed" if landing["limit"] is None else "drag: held at")


@pytest.mark.parametrize("name", list(CASES))
def test_relax_lands_the_issue_cases_between_their_pins(scenes, name):
    """The issue's target: with relax the handle lands within 5% of its target, the
    pins hold, and no frame leaves the range (checked above); the point handle and the
    pins get local controls."""
    _, _, polygon, handle, target, pins = CASES[name]
    session = EditSession(scenes(name))
    cage_id = session.lasso(polygon, boundary_interactions="relax")
    gesture, shown = drag_frames(session, cage_id, handle, target, pins)
    assert gesture.controls is not None and gesture.controls.kept[0]   # the handle has one
    session.apply_drag(gesture, shown[-1])
    landing = session.release(cage_id)["landing"]
    assert landing["missed_m"] <= 0.05 * landing["asked_m"], landing


def test_relax_lands_a_lone_handle_that_carry_holds(scenes):
    """zara01, the handle alone: carry keeps the interactions in the padding, whose blend
    fights a translation (no pins, so no local controls), and is held; relax lands."""
    _, _, polygon, handle, target, _ = CASES["zara01"]
    landed = {}
    for mode in ("carry", "relax"):
        session = EditSession(scenes("zara01"))
        cage_id = session.lasso(polygon, boundary_interactions=mode)
        session.drag(cage_id, [{"point": list(handle), "to": list(target)}])
        landed[mode] = session.release(cage_id)
    carry, relax = landed["carry"], landed["relax"]
    assert relax["landing"]["fraction"] >= 0.98 and relax["landing"]["limit"] is None
    assert carry["landing"]["fraction"] < 0.9 and carry["landing"]["limit"] is not None
    assert landing_summary(carry).startswith("drag: held at")
    assert landing_summary(relax).startswith("drag: landed")


def test_a_long_drag_in_keep_says_what_holds_it(scenes):
    """zara01, keep, the handle 3 m up: the edge range holds it, and the report names
    the 126 points of cut groups that hold the crowd."""
    session = EditSession(scenes("zara01"))
    cage_id = session.lasso(CASES["zara01"][2], boundary_interactions="keep")
    session.drag(cage_id, [{"point": [0.0, 9.5], "to": [0.0, 12.5]}])
    report = session.release(cage_id)
    assert report["landing"]["fraction"] < 0.9 and report["landing"]["held_by"]["count"] == 126
    assert "points of interactions cut by the cage hold it" in landing_summary(report)


def test_carry_takes_the_partners_frames_in_and_leaves_other_cages_alone(scenes):
    scene = scenes("zara02")
    _, _, polygon, *_ = CASES["zara02"]
    inter = scene.spatial
    session = EditSession(scene)
    kept = session.cage(session.lasso(polygon, boundary_interactions="keep"))
    cut_before = cut_interactions(kept.point_indices, scene.offsets, inter.a, inter.i,
                                  inter.b, inter.j)
    session.undo()
    # Another cage holds part of the partners: those frames stay out of the new cage.
    other = session.cage(session.lasso(box(2, -8, 4, 0)))
    carried = session.cage(session.lasso(polygon, boundary_interactions="carry"))
    added = np.setdiff1d(carried.point_indices, kept.point_indices)
    assert len(added) > 0 and np.isin(kept.point_indices, carried.point_indices).all()
    assert not np.intersect1d(carried.point_indices, other.point_indices).size
    cut_after = cut_interactions(carried.point_indices, scene.offsets, inter.a, inter.i,
                                 inter.b, inter.j)
    assert cut_after.sum() < cut_before.sum()
    # Every added point is a partner's interacting frame or a neighbour of one.
    ga, gb = scene.offsets[inter.a] + inter.i, scene.offsets[inter.b] + inter.j
    partners = np.unique(np.concatenate([ga[cut_before], gb[cut_before]]))
    near = np.unique(np.concatenate([partners - 1, partners, partners + 1]))
    assert np.isin(added, near).all()


def test_set_cage_is_one_undo_step_and_bad_settings_get_one_line(scenes):
    scene = scenes("zara02")
    session = EditSession(scene)
    cage_id = session.lasso(CASES["zara02"][2])
    before = session.cage(cage_id)
    points = scene.points.copy()
    session.set_cage(cage_id, "relax")
    assert session.cage(cage_id).params["boundary_interactions"] == "relax"
    session.set_cage(cage_id, "carry")
    assert len(session.cage(cage_id).point_indices) > len(before.point_indices)
    session.undo()
    session.undo()
    assert records_equal(session.cage(cage_id), before)
    np.testing.assert_array_equal(scene.points, points)
    session.redo()
    assert session.cage(cage_id).params["boundary_interactions"] == "relax"
    with pytest.raises(CageError, match="boundary_interactions: 'glue' is not one of keep, "
                                        "relax, carry"):
        session.set_cage(cage_id, "glue")
    t = session.convert(cage_id)
    with pytest.raises(CageError, match="is temporal"):
        session.set_cage(t, "relax")
    with pytest.raises(CageError, match="only spatial cages"):
        session.lasso([[0, 0], [5, 0], [5, 5]], space="temporal", boundary_interactions="keep")


def test_a_handle_or_pin_outside_the_cage_is_refused(scenes):
    scene = scenes("zara01")
    session = EditSession(scene)
    cage_id = session.lasso(CASES["zara01"][2])
    points, cages = scene.points.copy(), list(scene.cages)
    with pytest.raises(EditError, match=r"pin point \(30, 9.5\) is outside cage 'c1'"):
        session.drag(cage_id, [{"point": [0, 9.5], "to": [1, 9.5]}], [{"point": [30, 9.5]}])
    with pytest.raises(EditError, match=r"handle point \(0, 40\) is outside cage 'c1'"):
        session.drag(cage_id, [{"point": [0, 40], "to": [1, 40]}])
    np.testing.assert_array_equal(scene.points, points)
    assert scene.cages == cages
    assert session.undo() and not session.history.can_undo     # only the lasso


def test_script_ops_and_the_file_keep_the_setting(scenes, tmp_path):
    scene = scenes("zara02")
    session = EditSession(scene)
    _, _, polygon, handle, target, _ = CASES["zara02"]
    report = run_script(session, [
        {"op": "lasso", "id": "c1", "polygon": polygon, "boundary_interactions": "keep"},
        {"op": "set_cage", "cage": "c1", "boundary_interactions": "relax"},
        {"op": "drag", "cage": "c1", "handles": [{"point": list(handle), "to": list(target)}]},
        {"op": "release", "cage": "c1"}])
    assert report[-1]["result"]["landing"]["fraction"] >= 0.98
    path = tmp_path / "relaxed.crowd"
    save_scene(scene, path)
    assert load_scene(path).cages[0].params["boundary_interactions"] == "relax"
    with pytest.raises(ScriptError, match=r"op 1 \(set_cage\): boundary_interactions: must be one of keep, relax, carry, got 'x'"):
        run_script(EditSession(scenes("zara02")), [
            {"op": "lasso", "id": "c1", "polygon": polygon},
            {"op": "set_cage", "cage": "c1", "boundary_interactions": "x"}])
    with pytest.raises(ScriptError, match=r"op 0 \(set_cage\): missing field "
                                          r"'boundary_interactions'"):
        check_script({"ops": [{"op": "set_cage", "cage": "c1"}]})


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dx=st.floats(-2.0, 2.0), dy=st.floats(-2.0, 2.0),
       mode=st.sampled_from(["keep", "relax"]))
def test_random_drags_never_move_a_pin_nor_leave_the_range(scenes, dx, dy, mode):
    scene = scenes("zara02")
    _, _, polygon, handle, _, pins = CASES["zara02"]
    session = EditSession(scene)
    cage_id = session.lasso(polygon, boundary_interactions=mode)
    cage = session.cage(cage_id)
    target = (handle[0] + dx, handle[1] + dy)
    gesture, shown = drag_frames(session, cage_id, handle, target, pins, frames=4)
    for boundary in shown:
        ratios = edge_ratios(boundary, cage.boundary, polygon_edges(len(cage.boundary)))
        assert RANGE[0] - 1e-5 <= ratios.min() and ratios.max() <= RANGE[1] + 1e-5
        for pin in pins:
            assert np.linalg.norm(gesture.follow([pin], boundary)[0] - pin) < 1e-6
    session.apply_drag(gesture, shown[-1])
    assert session.release(cage_id)["method"] == "unchanged"


def test_figures_of_the_readme(scenes):
    """The README's table (``pytest tests/test_real_drags.py -k figures -s``).

    For each case and mode, with the pins and with the handle alone: points in the
    cage, interactions cut, relative-constraint points, how far the handle got, what
    held it, the largest move of an enclosed point over the handle's, and the edge
    ratio range over every frame.
    """
    rows = []
    for name, (_, _, polygon, handle, target, pins) in CASES.items():
        for with_pins in (True, False):
            for mode in ("keep", "relax", "carry"):
                session = EditSession(scenes(name))
                cage_id = session.lasso(polygon, boundary_interactions=mode)
                cage = session.cage(cage_id)
                gesture, shown = drag_frames(session, cage_id, handle, target,
                                             pins if with_pins else [])
                amplification, low, high = 0.0, 1.0, 1.0
                for boundary in shown:
                    moved = np.linalg.norm(gesture.follow([handle], boundary)[0] - handle)
                    step = np.hypot(*(gesture.values(boundary) - gesture.values_now).T).max()
                    amplification = max(amplification, step / moved if moved > 0 else 0.0)
                    ratios = edge_ratios(boundary, cage.boundary, polygon_edges(len(cage.boundary)))
                    low, high = min(low, ratios.min()), max(high, ratios.max())
                session.apply_drag(gesture, shown[-1])
                landing = session.release(cage_id)["landing"]
                assert amplification <= 1.5 + 1e-6 and 0.5 - 1e-5 <= low and high <= 2 + 1e-5
                rows.append(f"| {name} | {'2 pins' if with_pins else 'none'} | {mode} | "
                            f"{len(cage.point_indices)} | {len(gesture.cut)} | "
                            f"{len(gesture.held_by)} | {landing['fraction']:.0%} | "
                            f"{landing['limit'] or '-'} | {amplification:.2f} | "
                            f"{low:.2f}-{high:.2f} |")
    print("\n| data | pins | mode | points | cut | held | handle got | held by | "
          "max point / handle | edge ratios |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


def test_a_cage_outside_a_narrowed_range_still_drags_and_its_release_keeps_the_frame(scenes):
    """The range narrowed after an edit (the parameters panel): frames keep the range
    widened to take the cage in, instead of freezing and jumping at release."""
    session = EditSession(scenes("zara02"))
    cage_id = session.lasso(CASES["zara02"][2], boundary_interactions="relax")
    cage = session.cage(cage_id)
    top, bottom = int(np.argmax(cage.boundary[:, 1])), int(np.argmin(cage.boundary[:, 1]))
    session.drag(cage_id, [{"vertex": top, "to": (cage.boundary[top] + [0.0, 3.0]).tolist()}],
                 [{"vertex": bottom}])
    session.release(cage_id)
    stretched = edge_ratios(session.cage(cage_id).current_boundary, cage.boundary,
                            polygon_edges(len(cage.boundary)))
    assert stretched.max() > 1.3
    session.params.edge_ratio = (0.8, 1.25)
    gesture, shown = drag_frames(session, cage_id, (-2.0, -4.0), (-1.5, -3.5), [])
    assert gesture.ratio[1] == pytest.approx(stretched.max())
    assert np.abs(shown[-1] - gesture.now).max() > 0.1
    session.apply_drag(gesture, shown[-1])
    report = session.release(cage_id)
    assert report["method"] == "unchanged"
    np.testing.assert_array_equal(session.cage(cage_id).current_boundary,
                                  shown[-1][:len(cage.boundary)])


def test_set_cage_to_what_it_is_is_no_step_and_nonsense_is_refused(scenes):
    scene = scenes("zara02")
    session = EditSession(scene)
    cage_id = session.lasso(CASES["zara02"][2])
    order = [c.id for c in scene.cages]
    session.set_cage(cage_id, "keep")
    assert session.history.labels() == ["lasso"]
    for bad in (None, "Relax", 3):
        with pytest.raises(CageError, match="boundary_interactions: .* is not one of"):
            session.set_cage(cage_id, bad)
    session.lasso(box(3, -8, 5, 0))
    session.set_cage(cage_id, "relax")
    assert [c.id for c in scene.cages] == order + ["c2"]   # in place: same colour
    report = None
    session.drag(cage_id, [{"point": [-2.0, -4.0], "to": [-1.0, -3.0]}])
    report = session.release(cage_id)
    # Only interactions with a side in the cage are counted as relaxed.
    inter = scene.spatial
    inside = np.zeros(scene.n_points, dtype=bool)
    inside[session.cage(cage_id).point_indices] = True
    touching = inside[scene.offsets[inter.a] + inter.i] | inside[scene.offsets[inter.b] + inter.j]
    assert 0 < report["relaxed_interactions"] <= touching.sum() < len(inter)


def test_a_file_with_an_unknown_setting_is_refused_in_one_line(scenes, tmp_path):
    import zipfile

    from crowdcage_app.scene.model import SceneError

    session = EditSession(scenes("zara02"))
    session.lasso(CASES["zara02"][2])
    good, bad = tmp_path / "good.crowd", tmp_path / "bad.crowd"
    save_scene(session.scene, good)
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "manifest.json":
                data = data.replace(b'"boundary_interactions": "keep"',
                                    b'"boundary_interactions": "glue"')
            dst.writestr(item, data)
    with pytest.raises(SceneError, match=r"cage 'c1'.params.boundary_interactions: 'glue' "
                                         r"is not one of keep, relax, carry"):
        load_scene(bad)


def test_a_handle_dragged_over_a_pin_does_not_fold_the_cage(scenes):
    """zara01 without its interactions (the issue's case), pins 1.5 m and 3.5 m from the
    handle: no frame turns the cage or the map inside out, neither dragging away from
    the near pin nor over it."""
    from crowdcage_app.scene.model import SpatialInteractions

    results = {}
    for name, target in (("away", (2.1, 9.5)), ("over", (-2.1, 9.5))):
        scene = scenes("zara01")
        scene.spatial = SpatialInteractions()
        session = EditSession(scene)
        cage_id = session.lasso(CASES["zara01"][2])
        cage = session.cage(cage_id)
        gesture, shown = drag_frames(session, cage_id, (0.0, 9.5), target,
                                     [(-1.5, 9.5), (0.0, 13.0)])
        with_paths = triangles_with_points(cage, cage.mvc @ cage.boundary)
        for frame in shown:
            assert (signed_areas(gesture.mesh(frame), cage.triangles)[with_paths] > 0).all()
        session.apply_drag(gesture, shown[-1])
        results[name] = session.release(cage_id)["landing"]
    # Both ways the map would fold before the handle gets there: ahead of the handle
    # towards the boundary, which stays, or over the pin.
    for result in results.values():
        assert result["limit"] == "fold" and 0.2 < result["fraction"] < 0.9


@pytest.mark.parametrize("pins", [[], [(-5.0, -4.0), (1.0, -4.0)]])
def test_an_undo_step_does_not_keep_its_gesture(scenes, pins):
    """The history holds the values a drag changed, not its solver and update matrix,
    and a released gesture is freed at once, without the cyclic collector (which let
    1.9 GB of gestures pile up over 150 drags on Table 2 row d)."""
    import gc
    import weakref

    session = EditSession(scenes("zara02"))
    cage_id = session.lasso(CASES["zara02"][2], boundary_interactions="relax")
    gc.disable()
    try:
        gesture, shown = drag_frames(session, cage_id, (-2.0, -4.0), (-1.0, -3.0), pins)
        alive = weakref.ref(gesture)
        session.apply_drag(gesture, shown[-1])
        session.release(cage_id)
        moved = session.scene.points.copy()
        del gesture, shown
        assert alive() is None
    finally:
        gc.enable()
    session.undo()
    session.redo()
    np.testing.assert_array_equal(session.scene.points, moved)


def nearest_points(scene, index, places):
    """The enclosed points ``index`` nearest each of ``places``: global indices."""
    pts = scene.points[index]
    return np.array([index[np.argmin(np.hypot(*(pts - p).T))] for p in places])


def test_a_second_drag_between_pins_holds_them_on_a_cage_already_deformed(scenes):
    """Pins on path points: those points stay put in both drags, the second starting
    where the first left the cage (its interior no longer a function of the boundary)."""
    import dataclasses

    scene = scenes("zara02")
    session = EditSession(scene)
    cage_id = session.lasso(CASES["zara02"][2], boundary_interactions="relax")
    index = session.cage(cage_id).point_indices
    held = nearest_points(scene, index, [(-5.0, -4.0), (1.0, -4.0)])
    pins = [{"point": scene.points[g].tolist()} for g in held]
    handle = scene.points[nearest_points(scene, index, [(-2.0, -4.0)])[0]].copy()
    before = scene.points[held].copy()
    for step in (0, 1):
        start = handle + 0.5 * step
        gesture = session.begin_drag(cage_id, [{"point": start.tolist(), "to": (start + 0.5).tolist()}], pins)
        np.testing.assert_allclose(gesture.dragged_start[0], start, atol=1e-9)
        first = gesture.solve(start)                  # the target where it starts
        np.testing.assert_allclose(gesture.values(first), gesture.values_now, atol=1e-9)
        for k in range(1, 6):
            frame = gesture.solve(start + 0.5 * k / 5)
        session.apply_drag(gesture, frame)
        session.release(cage_id)
        np.testing.assert_allclose(scene.points[held], before, atol=1e-6)
    assert session.cage(cage_id).deformed.shape == session.cage(cage_id).vertices.shape
    # A rotated cage (its mesh and points turned 90 degrees about the cage's centre).
    cage = session.cage(cage_id)
    centre = cage.current_vertices.mean(axis=0)
    turn = np.array([[0.0, -1.0], [1.0, 0.0]])
    scene.points[cage.point_indices] = (scene.points[cage.point_indices] - centre) @ turn.T + centre
    scene.cages = [dataclasses.replace(cage, deformed=(cage.current_vertices - centre) @ turn.T
                                       + centre)]
    pins = [{"point": scene.points[g].tolist()} for g in held]
    start = scene.points[nearest_points(scene, index, [centre])[0]].copy()
    gesture = session.begin_drag(cage_id, [{"point": start.tolist(), "to": (start + 0.3).tolist()}],
                                 pins)
    np.testing.assert_allclose(gesture.dragged_start[0], start, atol=1e-9)
    frame = gesture.solve(start + 0.3)
    session.apply_drag(gesture, frame)
    moved_pins = np.hypot(*(scene.points[held] - np.array([p["point"] for p in pins])).T)
    assert moved_pins.max() < 1e-6


def test_two_handles_at_one_place_are_refused_in_one_line(scenes):
    session = EditSession(scenes("zara02"))
    cage_id = session.lasso(CASES["zara02"][2])
    corner = session.cage(cage_id).boundary[5].tolist()
    with pytest.raises(EditError, match=r"two handles or pins at \(.*\); one place can be "
                                        r"dragged or pinned, not both"):
        session.drag(cage_id, [{"vertex": 5, "to": [corner[0] + 1, corner[1]]}],
                     [{"point": corner}])
    with pytest.raises(EditError, match="two handles or pins at"):
        session.drag(cage_id, [{"point": [-2.0, -4.0], "to": [-1.0, -3.0]}],
                     [{"point": [-2.0, -4.0 + 1e-6]}])


def test_a_plain_drag_after_a_local_one_starts_where_the_cage_is(scenes):
    """After a drag with local controls the interior is no function of the boundary; a
    following drag without pins solves on the mesh as it is, so a still mouse moves
    nothing even with no amplification bound to hide a jump."""
    session = EditSession(scenes("zara02"))
    session.params.max_amplification = float("inf")
    cage_id = session.lasso(CASES["zara02"][2], boundary_interactions="relax")
    _, _, _, handle, target, pins = CASES["zara02"]
    gesture, shown = drag_frames(session, cage_id, handle, target, pins)
    session.apply_drag(gesture, shown[-1])
    session.release(cage_id)
    gesture = session.begin_drag(cage_id, [{"point": [-3.0, -6.0], "to": [-2.5, -6.0]}])
    assert gesture.controls is None and gesture.rest_is_now
    still = gesture.solve(gesture.dragged_start)
    # Micrometres at most (the solve's convergence and the float32 update), where the
    # mean value interior took 3.5 cm.
    np.testing.assert_allclose(gesture.values(still), gesture.values_now, atol=1e-6)
    np.testing.assert_allclose(gesture.mesh(still), session.cage(cage_id).current_vertices,
                               atol=1e-6)


def test_an_amplification_bound_below_one_is_refused(scenes):
    session = EditSession(scenes("zara02"))
    cage_id = session.lasso(CASES["zara02"][2])
    session.params.max_amplification = 0.5
    with pytest.raises(EditError, match=r"max_amplification: must be a number >= 1 \(inf: "
                                        r"no bound\), got 0.5"):
        session.drag(cage_id, [{"point": [-2.0, -4.0], "to": [-1.0, -3.0]}])


def test_the_paper_drag_model_shows_what_the_issue_found_on_zara02(scenes):
    """The ``paper`` model keeps section 5 as published: unbounded frames, and a release
    that gives back most of the drag (the issue measured 0.05 m of 1.4 m)."""
    _, _, polygon, handle, target, pins = CASES["zara02"]
    asked = float(np.hypot(*(np.subtract(target, handle))))
    moved = {}
    for model in ("paper", "landing"):
        session = EditSession(scenes("zara02"))
        cage_id = session.lasso(polygon, boundary_interactions="keep")
        session.drag(cage_id, [{"point": list(handle), "to": list(target)}],
                     [{"point": list(p)} for p in pins], model=model)
        report = session.release(cage_id)
        assert report["model"] == model
        moved[model] = report["landing"]["moved_m"]
        if model == "paper":
            assert report["method"] != "unchanged"
            ratios = edge_ratios(session.cage(cage_id).current_boundary,
                                 session.cage(cage_id).boundary, polygon_edges(len(session.cage(cage_id).boundary)))
            assert RANGE[0] - 1e-6 <= ratios.min() and ratios.max() <= RANGE[1] + 1e-6
    assert moved["paper"] < 0.2 * asked
    assert moved["landing"] == pytest.approx(asked, rel=0.02)
