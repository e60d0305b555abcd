"""Level of detail in the spatial view: culled paths, thinned glyphs, a budgeted preview.

Zoomed in, the path curves hold the pieces of path near the view and a pan brings in
the rest; zoomed out on a crowd, glyphs are thinned so that the paths show between
them; a drag preview of a big cage draws a bounded number of rows.  What is drawn is
always where the scene (or the preview) has it.
"""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402

from crowdcage_app.scene.samples import table2  # noqa: E402
from crowdcage_app.scene.sampling import positions_at  # noqa: E402
from crowdcage_app.ui import spatial_view  # noqa: E402
from crowdcage_app.ui.bench_gui import gui_targets  # noqa: E402
from crowdcage_app.ui.path_layers import (PIECE, lod_indices, piece_bounds,  # noqa: E402
                                          visible_connect, visible_rows)
from crowdcage_app.ui.spatial_view import glyph_subset  # noqa: E402
from crowdcage_app.ui.spatial_view import _Preview, outside_rows  # noqa: E402
from crowdcage_app.ui.transform_gizmo import centroid  # noqa: E402
from test_ui_editor import (drag_latest_vertex_later, drag_top_vertex, key,  # noqa: E402
                            lasso_block, settle, show_window, temporal_lasso)
from test_ui_editor import messages, window  # noqa: E402,F401 - fixtures
from test_ui_widgets import move, press, release, to_pixel  # noqa: E402


def segments(rows, connect):
    """The set of drawn segments ``(row, next row)`` of a curve."""
    rows = np.asarray(rows)
    joined = np.flatnonzero(np.asarray(connect)[:-1])
    return set(zip(rows[joined].tolist(), rows[joined + 1].tolist()))


def inside(points, region):
    x0, y0, x1, y1 = region
    return (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)


# -- culling, on arrays ------------------------------------------------------------------------
def test_culled_pieces_draw_every_segment_that_meets_the_region_and_no_other():
    rng = np.random.default_rng(3)
    n = 20 * PIECE + 17
    points = np.cumsum(rng.normal(size=(n, 2)), axis=0)
    connect = rng.random(n) > 0.05            # paths broken here and there
    connect[-1] = False
    rows = np.arange(n)
    whole = segments(rows, connect)
    region = (-5.0, -5.0, 5.0, 5.0)
    place = visible_rows(piece_bounds(points[:, 0], points[:, 1]), connect, region)
    drawn = segments(place, visible_connect(place, connect))
    assert drawn <= whole and len(place) < n
    near = inside(points, region)
    wanted = {(a, b) for a, b in whole if near[a] or near[b]}
    assert wanted and wanted <= drawn
    # A region holding everything draws the curve as it is.
    assert visible_rows(piece_bounds(points[:, 0], points[:, 1]), connect,
                        (-1e9, -1e9, 1e9, 1e9)) is None


def test_a_level_of_detail_keeps_every_strideth_frame_and_each_last_one():
    lengths = np.random.default_rng(4).integers(0, 40, size=60)
    lengths[:4] = [0, 1, 2, 17]
    offsets = np.r_[0, np.cumsum(lengths)]
    for stride in (1, 2, 4, 16, 64):
        rows, char = lod_indices(offsets, stride)
        want_rows, want_char = every_strideth(offsets, stride)
        assert np.array_equal(rows, want_rows) and np.array_equal(char, want_char)


# -- glyph thinning, on arrays --------------------------------------------------------------------
def test_glyphs_are_thinned_where_they_crowd_and_the_sparser_set_is_a_subset():
    rng = np.random.default_rng(5)
    crowded = rng.random((4000, 2)) * 10.0          # 4,000 glyphs in 10 x 10 m
    loose = np.c_[np.arange(50) * 100.0, np.zeros(50)]   # 50 glyphs 100 m apart
    chars, none = np.arange(4000), np.zeros(4000, dtype=bool)
    near = glyph_subset(crowded, chars, (0.001, 0.001), none)   # 1 px = 1 mm: no crowding
    far = glyph_subset(crowded, chars, (0.1, 0.1), none)        # the same crowd, zoomed out
    farther = glyph_subset(crowded, chars, (0.4, 0.4), none)
    assert near.all() and 0 < farther.sum() < far.sum() < len(crowded)
    assert not (farther & ~far).any()            # zooming out only takes glyphs away
    assert glyph_subset(loose, np.arange(50), (1.0, 1.0), np.zeros(50, dtype=bool)).all()
    keep = np.zeros(4000, dtype=bool)
    keep[[7, 1234]] = True                       # the selected characters stay
    assert glyph_subset(crowded, chars, (0.4, 0.4), keep)[[7, 1234]].all()
    # Which are drawn goes with the characters, not with their places in the arrays.
    order = np.random.default_rng(6).permutation(4000)
    assert np.array_equal(glyph_subset(crowded[order], chars[order], (0.4, 0.4), none),
                          farther[order])


def test_the_gizmo_centre_is_the_mean_of_the_enclosed_points():
    points = np.random.default_rng(2).normal(size=(500, 2)) * 1e3 + 5e3
    for indices in (np.arange(40, 460), np.r_[3, 7, np.arange(100, 300)], np.arange(500)):
        outside = outside_rows(len(points), indices)
        assert np.array_equal(np.sort(np.r_[indices, outside]), np.arange(len(points)))
        for centre in (centroid(points, indices, outside), centroid(points, indices, None)):
            assert np.allclose(centre, points[indices].mean(axis=0), rtol=0, atol=1e-9)


def test_a_preview_finds_its_rows_in_the_cage_from_the_cage_or_from_the_rest():
    rng = np.random.default_rng(8)
    indices = np.sort(rng.choice(1000, 900, replace=False))
    rows = np.sort(rng.choice(1000, 300))                 # some outside, some repeated
    want = np.searchsorted(indices, rows)[np.isin(rows, indices)]
    points = np.zeros((1000, 2))
    for outside in (None, outside_rows(1000, indices)):
        place = _Preview(points, indices, outside).place(rows)
        assert np.array_equal(place, want) and np.array_equal(indices[place],
                                                              rows[np.isin(rows, indices)])


def test_the_gui_benchmark_reports_met_or_missed_for_each_target():
    result = {"row": "e", "fps": 31.0, "live_latency_ms": 60.0, "ui_blocked_ms": 90.0,
              "begin_ms": 900.0, "release_ms": 1600.0, "pan_fps": 29.0, "zoom_fps": 45.0}
    verdicts = {t["target"]: t["met"] for t in gui_targets(result)}
    assert verdicts == {"fps >= 30": True, "live_latency_ms <= 50": False,
                        "ui_blocked_ms <= 100": True, "begin_ms <= 1000": True,
                        "release_ms <= 1500": False, "pan_fps >= 30": False,
                        "zoom_fps >= 30": True}
    assert {t["target"]: t["met"] for t in gui_targets({**result, "row": "d"})}[
        "ui_blocked_ms <= 50"] is False


def test_the_gui_benchmark_prints_a_line_per_target(monkeypatch, capsys):
    import sys
    import types

    from crowdcage_app.bench import cli
    result = {"row": "e", "fps": 31.0, "live_latency_ms": 60.0, "ui_blocked_ms": 90.0,
              "begin_ms": 900.0, "release_ms": 1600.0, "pan_fps": 29.0, "zoom_fps": 45.0}
    fake = types.ModuleType("crowdcage_app.ui.bench_gui")
    fake.run_gui_bench = lambda repeat=3, row="d": {**result, "targets": gui_targets(result)}
    monkeypatch.setitem(sys.modules, "crowdcage_app.ui.bench_gui", fake)
    assert cli.main(["--gui", "--rows", "e"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "target row e: fps >= 30: 31.00 vs 30.00 (ratio 0.97): met" in lines
    assert "target row e: release_ms <= 1500: 1600.00 vs 1500.00 (ratio 1.07): MISSED" in lines
    assert not any(line.startswith("targets") for line in lines)


# -- the view -----------------------------------------------------------------------------------------
@pytest.fixture
def crowd(qtbot, tmp_path, messages):  # noqa: F811 - the fixture above
    """The editor on Table 2 row (c): 398 characters, 71,640 points."""
    win = show_window(qtbot, table2("c"), None, tmp_path / "state")
    yield win
    win.dirty = False
    win.close()


def set_view(view, cx, cy, width):
    aspect = view.viewport().height() / view.viewport().width()
    view.getViewBox().setRange(xRange=(cx - width / 2, cx + width / 2),
                               yRange=(cy - aspect * width / 2, cy + aspect * width / 2),
                               padding=0)
    QtWidgets.QApplication.processEvents()


def drawn_segments(view):
    out = set()
    for curve, rows in zip(view.layers.curves, view.layers._rows):
        x, y = curve.getData()
        if len(rows):
            assert np.array_equal(np.c_[x, y], view.scene_data.points[rows])
            out |= segments(rows, curve.opts["connect"])
    return out


def every_strideth(offsets, stride):
    """Rows of the frames ``0, stride, 2 stride, ...`` and the last one of each path."""
    char = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    frame = np.arange(offsets[-1]) - offsets[:-1][char]
    keep = (frame % stride == 0) | (np.r_[char[1:] != char[:-1], True])
    return np.flatnonzero(keep), char[keep]


def stride_segments(scene, stride):
    """Every segment a view draws at ``stride`` without culling."""
    kept, char = every_strideth(scene.offsets, stride)
    return segments(kept, np.r_[char[1:] == char[:-1], False])


def test_zoomed_in_the_view_draws_the_paths_near_it_and_a_pan_brings_the_rest(crowd):
    view, scene = crowd.spatial, crowd.scene_data
    x0, y0, x1, y1 = scene.extent()
    width = (x1 - x0) / 12
    for cx in (x0 + 2 * width, x0 + 6 * width):     # a pan of four view widths
        set_view(view, cx, 0.5 * (y0 + y1), width)
        (vx0, vx1), (vy0, vy1) = view.getViewBox().viewRange()
        every = stride_segments(scene, view.layers.stride)
        drawn = drawn_segments(view)
        near = inside(scene.points, (vx0, vy0, vx1, vy1))
        wanted = {(a, b) for a, b in every if near[a] or near[b]}
        assert wanted and wanted <= drawn <= every
        assert len(drawn) < 0.5 * len(every)      # the rest of the crowd is not drawn
    view.fit()
    QtWidgets.QApplication.processEvents()
    assert drawn_segments(view) == stride_segments(scene, view.layers.stride)


def test_zoomed_out_glyphs_are_thinned_to_characters_where_they_are(crowd):
    view, scene = crowd.spatial, crowd.scene_data
    x0, y0, x1, y1 = scene.extent()
    set_view(view, 0.5 * (x0 + x1), 0.5 * (y0 + y1), 5 * (x1 - x0))
    pos, _, present = positions_at(scene, crowd.current_time)
    x, y = view.characters.getData()
    drawn = np.c_[x, y]
    assert 0 < len(drawn) < present.sum()          # fewer glyphs than characters...
    everyone = np.flatnonzero(present)
    shown = everyone[glyph_subset(pos[present], everyone, view._pixel(),
                                  np.zeros(len(everyone), dtype=bool))]
    assert np.array_equal(drawn, pos[shown])       # ...each where its character is
    # A selected character always has its glyph.
    hidden = int(np.setdiff1d(np.flatnonzero(present), shown)[0])
    crowd.editor.select(characters={hidden})
    QtWidgets.QApplication.processEvents()
    x, y = view.characters.getData()
    assert (np.hypot(x - pos[hidden, 0], y - pos[hidden, 1]) == 0).any()
    # Zoomed in, every character in the view has its glyph.
    crowd.editor.select()
    set_view(view, *pos[hidden], 8.0)
    (vx0, vx1), (vy0, vy1) = view.getViewBox().viewRange()
    seen = present & inside(pos, (vx0, vy0, vx1, vy1))
    x, y = view.characters.getData()
    assert seen.sum() > 1 and set(map(tuple, pos[seen])) <= set(zip(x, y))


def test_a_big_preview_draws_a_bounded_number_of_rows_and_its_glyphs_follow(window, qtbot,
                                                                        monkeypatch):
    scene = window.scene_data
    before = scene.points.copy()
    cage_id = lasso_block(window, qtbot, 5.0, 60.0)
    key(window, QtCore.Qt.Key.Key_V)
    view, item = window.spatial, window.editor.layers["spatial"].items[cage_id]
    cage = window.session.cage(cage_id)
    still = len(view.layers.rows)
    monkeypatch.setattr(spatial_view, "PREVIEW_ROWS", still // 16 + 1)
    start = drag_top_vertex(window, qtbot, cage_id)
    # Sixteen times coarser than the still picture (run ends aside), not twice.
    assert view.layers.coarser == 16 and len(view.layers.rows) < 2 * still // 16
    # The glyphs are where the characters are on the previewed paths (the preview
    # carries each character's frames around the time).
    boundary = item.vertices[:len(cage.boundary)]
    moved = before.copy()
    moved[cage.point_indices] += (cage.padding[:, None] * cage.mvc) @ (
        boundary - cage.current_boundary)
    view._glyphs_at = 0.0
    view.preview_points(view.preview_rows, moved[cage.point_indices[view.preview_rows]])
    pos, _, present = positions_at(dataclasses.replace(scene, points=moved), window.current_time)
    x, y = view.characters.getData()
    assert np.abs(np.c_[x, y] - pos[present]).max() < 1e-9
    assert np.abs(pos[present] - positions_at(scene, window.current_time)[0][present]).max() > 1.0
    release(view, start + QtCore.QPointF(0, -70))
    settle(window, qtbot)
    assert view.layers.coarser == 1 and len(view.layers.rows) == still


def test_after_a_temporal_drag_the_glyphs_are_where_the_new_times_put_them(window, qtbot):
    scene = window.scene_data
    temporal_lasso(window, qtbot)
    key(window, QtCore.Qt.Key.Key_V)
    window.track.cursor.setValue(9.0)             # inside the cage's 5-12 s
    before = positions_at(scene, window.current_time)[0]
    drag_latest_vertex_later(window, qtbot)
    pos, _, present = positions_at(scene, window.current_time)
    x, y = window.spatial.characters.getData()
    assert np.abs(pos - before).max() > 0.1           # the times moved under the cursor
    assert np.array_equal(np.c_[x, y], pos[present])
