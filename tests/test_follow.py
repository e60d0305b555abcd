"""The ``follow`` op (issue 17): a cage's group walks along a drawn curve.

The issue's quality targets, on a synthetic block walking straight that then follows a
quarter circle of radius 40 m, and on a real zara01 group following a drawn S:

- every walker stays in its lane: its distance from the target curve is its old offset
  from the source curve, within 0.3 m;
- with ``keep_speed`` every walker's speed is kept within 10%;
- each walker's distance to its nearest neighbour changes by a ratio in [0.7, 1.4];
- no new collisions (``quality.min_distance`` before and after, and the group's
  closest approach to anyone) and turning at most 0.35 rad a frame.

Bad input is refused in one line with the scene and the history as they were; a follow
is one undo step undone and redone bit for bit, and a script gives what the session
gives.  ``python tests/test_follow.py`` prints the figures.
"""

import functools
import re

import numpy as np
import pytest
import shapely
from scipy.spatial import cKDTree

from conftest import SAMPLE_SCENES
from crowdcage_app.edit.ops.follow import group_centreline
from crowdcage_app.edit.quality import edge_ratios, min_distance
from crowdcage_app.edit.registry import operations
from crowdcage_app.edit.script import ScriptError, check_script, run_script
from crowdcage_app.edit.session import EditParams, EditSession
from crowdcage_app.geometry.curves import Curve
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.model import Scene, SceneError, records_equal
from crowdcage_app.scene.sampling import positions_at
from crowdcage_app.scene.validate import validate

LANE_M = 0.3
SPEED = 0.10
NEIGHBOURS = (0.7, 1.4)
TURN = 0.35
RADIUS = 40.0
#: The zara01 group of four that walks together down the middle (rows 121-124).
GROUP = [121, 122, 123, 124]


# -- scenes -------------------------------------------------------------------------------
def block(lanes=5, ranks=8, gap=0.8, speed=1.3, fps=10.0, duration=44.0):
    """``lanes`` x ``ranks`` walkers ``gap`` apart walking +x at ``speed``: the rear rank
    from x = 0, the front rank ahead; 44 s make the walk as long as the quarter circle."""
    n, frames = lanes * ranks, int(round(duration * fps)) + 1
    rank, lane = np.divmod(np.arange(n), lanes)
    t = np.arange(frames) / fps
    x = np.repeat((ranks - 1 - rank) * gap, frames) + np.tile(speed * t, n)
    y = np.repeat((lane - (lanes - 1) / 2) * gap, frames)
    return validate(Scene(names=[f"walker {k}" for k in range(n)],
                          ids=np.arange(n, dtype=np.int64), fps=np.full(n, fps),
                          offsets=np.arange(n + 1, dtype=np.int64) * frames,
                          points=np.stack([x, y], axis=1), times=np.tile(t, n)))


@functools.lru_cache(maxsize=None)
def _caged_block():
    scene = block()
    end = float(scene.points[:, 0].max())
    EditSession(scene).lasso([[-2, -3], [end + 2, -3], [end + 2, 3], [-2, 3]], cage_id="c1")
    return scene


def block_session():
    """A session over :func:`block` with cage ``c1`` around every walker's whole walk
    (made once: the lasso of 17,640 points takes seconds)."""
    return EditSession(_caged_block().copy())


def quarter_circle(radius=RADIUS, start=(0.0, 0.0), left=True, n=91):
    """From ``start`` heading +x, turning left (or right) through 90 degrees."""
    a = np.linspace(0.0, np.pi / 2, n)
    side = 1.0 if left else -1.0
    return np.c_[start[0] + radius * np.sin(a), start[1] + side * radius * (1 - np.cos(a))]


@functools.lru_cache(maxsize=None)
def _zara():
    return load_scene(SAMPLE_SCENES / "zara.crowd")


def zara_group_session():
    """zara01 with a spatial cage ``g`` around :data:`GROUP` alone: the time-track lasso
    over their rows, converted (as the editor's Convert does)."""
    scene = _zara().copy()
    session = EditSession(scene)
    t0 = min(scene.track(c)[0] for c in GROUP) - 1
    t1 = max(scene.track(c)[-1] for c in GROUP) + 1
    lo, hi = GROUP[0] - 0.5, GROUP[-1] + 0.5
    session.lasso([[t0, lo], [t1, lo], [t1, hi], [t0, hi]], space="temporal", cage_id="t")
    session.convert("t", "g")
    return session


def drawn_s(curve, amplitude=-1.0, samples=31, jitter=0.01, seed=0):
    """An S drawn over ``curve``: ``samples`` mouse positions a full sine period across
    it, ``amplitude`` metres to its left, with a hand's ``jitter`` (metres)."""
    u = np.linspace(0.0, 1.0, samples)
    s = curve.place(u * curve.length, amplitude * np.sin(2 * np.pi * u))
    return s + np.random.default_rng(seed).normal(0.0, jitter, s.shape)


# -- quality figures ------------------------------------------------------------------------
def lane_errors(before, after, chars, source, target):
    """Per walker, the largest ``| distance from target - |offset from source| |`` over
    its frames that lie along the curves (metres)."""
    line = shapely.LineString(target.points)
    out = []
    for c in chars:
        s, d = source.project(before.path(c))
        along = (s >= 0) & (s <= source.length)
        moved = shapely.distance(line, shapely.points(after.path(c)))
        out.append(float(np.abs(moved - np.abs(d))[along].max()))
    return np.array(out)


def speed_ratios(before, after, chars):
    """Every moving step's speed after over before."""
    out = []
    for c in chars:
        old = np.hypot(*np.diff(before.path(c), axis=0).T) / np.diff(before.track(c))
        new = np.hypot(*np.diff(after.path(c), axis=0).T) / np.diff(after.track(c))
        out.append(new[old > 1e-6] / old[old > 1e-6])
    return np.concatenate(out)


def turning(scene, chars):
    """Every frame's change of heading, radians."""
    out = []
    for c in chars:
        v = np.diff(scene.path(c), axis=0)
        a = np.diff(np.arctan2(v[:, 1], v[:, 0]))
        out.append(np.abs((a + np.pi) % (2 * np.pi) - np.pi))
    return np.concatenate(out)


def _sampled(before, after, chars, step):
    t0 = max(min(before.track(c)[0] for c in chars), min(after.track(c)[0] for c in chars))
    t1 = min(max(before.track(c)[-1] for c in chars), max(after.track(c)[-1] for c in chars))
    for t in np.arange(t0, t1, step):
        pb, _, hb = positions_at(before, float(t))
        pa, _, ha = positions_at(after, float(t))
        yield pb, pa, hb, ha


def neighbour_ratios(before, after, chars, step=0.4):
    """Each walker's distance to its nearest fellow walker (of ``chars``) after over
    before, at the times both are there, sampled every ``step`` s."""
    chars = np.asarray(chars)
    out = []
    for pb, pa, hb, ha in _sampled(before, after, chars, step):
        here = chars[hb[chars] & ha[chars]]
        if len(here) < 2:
            continue
        db = cKDTree(pb[here]).query(pb[here], k=2)[0][:, 1]
        da = cKDTree(pa[here]).query(pa[here], k=2)[0][:, 1]
        out.append(da / db)
    return np.concatenate(out)


def pair_ratios(before, after, chars, step=0.4, within=1.2):
    """Distance ratios of the pairs of ``chars`` closer than ``within`` m before: how far
    the formation itself (not only each walker's spacing) is kept."""
    chars = np.asarray(chars)
    out = []
    for pb, pa, hb, ha in _sampled(before, after, chars, step):
        here = chars[hb[chars] & ha[chars]]
        i, j = np.triu_indices(len(here), 1)
        db = np.hypot(*(pb[here][i] - pb[here][j]).T)
        da = np.hypot(*(pa[here][i] - pa[here][j]).T)
        out.append(da[db < within] / db[db < within])
    return np.concatenate(out)


def closest_to_group(scene, chars, step=0.2):
    """The closest any of ``chars`` comes to anyone else (metres), sampled."""
    chars = np.asarray(chars)
    best = np.inf
    t0 = min(scene.track(c)[0] for c in chars)
    t1 = max(scene.track(c)[-1] for c in chars)
    for t in np.arange(t0, t1, step):
        pos, _, here = positions_at(scene, float(t))
        present = np.flatnonzero(here)
        mine = chars[here[chars]]
        if len(mine) == 0 or len(present) < 2:
            continue
        d, _ = cKDTree(pos[present]).query(pos[mine], k=2)
        best = min(best, float(d[:, 1].min()))
    return best


def figures(before, after, chars, source, target):
    """The issue's quality figures of a follow."""
    nn = neighbour_ratios(before, after, chars)
    pairs = pair_ratios(before, after, chars)
    speed = speed_ratios(before, after, chars)
    return {"lane_m": float(lane_errors(before, after, chars, source, target).max()),
            "speed": (float(speed.min()), float(speed.max())),
            "neighbours": (float(nn.min()), float(nn.max())),
            "pairs": (float(pairs.min()), float(pairs.max())),
            "min_distance_m": (min_distance(before), min_distance(after)),
            "closest_m": (closest_to_group(before, chars), closest_to_group(after, chars)),
            "turn_rad": (float(turning(before, chars).max()), float(turning(after, chars).max()))}


def assert_targets(f, keep_speed=True, radius=0.5):
    assert f["lane_m"] <= LANE_M, f
    if keep_speed:
        assert 1 - SPEED <= f["speed"][0] and f["speed"][1] <= 1 + SPEED, f
    assert NEIGHBOURS[0] <= f["neighbours"][0] and f["neighbours"][1] <= NEIGHBOURS[1], f
    # No new collisions: nobody closer than before, or than the collision radius.
    assert f["min_distance_m"][1] >= min(f["min_distance_m"][0], radius), f
    assert f["closest_m"][1] >= min(f["closest_m"][0], radius), f
    assert f["turn_rad"][1] <= max(TURN, f["turn_rad"][0]), f


def one_step(session, via="session", **fields):
    """A follow as one undo step, undone and redone bit for bit; (result, before, after)."""
    before, labels = session.scene.copy(), session.history.labels()
    if via == "session":
        result = session.run("follow", **fields)
    else:
        result = run_script(session, check_script({"ops": [{"op": "follow", **fields}]}))[0]["result"]
    after = session.scene.copy()
    assert session.history.labels() == labels + ["follow"]
    assert session.undo() and records_equal(session.scene, before)
    assert session.redo() and records_equal(session.scene, after)
    validate(session.scene)
    return result, before, after


# -- the quarter circle -----------------------------------------------------------------------
def follow_quarter_circle(keep_speed=True, left=True):
    session = block_session()
    source = group_centreline(session.scene, session.cage("c1"))
    target = Curve.from_points(quarter_circle(left=left), "to")
    result, before, after = one_step(session, cage="c1", to=target.points.tolist(),
                                     keep_speed=keep_speed)
    return session, result, before, after, source, target


@pytest.mark.parametrize("left", [True, False])
def test_a_block_follows_a_quarter_circle_in_its_lanes_at_its_speed(left):
    session, result, before, after, source, target = follow_quarter_circle(left=left)
    chars = np.arange(before.n_characters)
    f = figures(before, after, chars, source, target)
    assert_targets(f)
    assert f["lane_m"] < 1e-3 and abs(f["speed"][0] - 1) < 1e-9 and abs(f["speed"][1] - 1) < 1e-9
    # The straight block's centreline is its middle lane, from the rear to the front.
    assert np.allclose(source.points[[0, -1]], [[0, 0], [62.8, 0]], atol=1e-6)
    assert result["mapping"] == "proportional" and abs(result["scale"] - 1) < 1e-3
    assert result["lateral_m"] == pytest.approx(1.6)
    # The ends of the walk land at the ends of the arc; the rear rank starts where it was.
    middle_rear, middle_front = 37, 2
    assert np.allclose(after.points[after.offsets[middle_rear]], [0.0, 0.0], atol=1e-9)
    assert np.allclose(after.points[after.offsets[middle_front + 1] - 1], target.points[-1],
                       atol=1e-2)
    # The front rank walks the whole quarter turn: its last heading is +y (or -y).
    front = after.offsets[1:6] - 1
    last = after.points[front] - after.points[front - 1]
    assert np.allclose(last / np.hypot(*last.T)[:, None], [0, 1 if left else -1], atol=0.03)
    ratios = edge_ratios(session.cage("c1"))
    assert 0.9 < ratios.min() and ratios.max() < 1.1


def test_without_keep_speed_the_formation_is_kept_and_the_times_are_not_touched():
    session, result, before, after, source, target = follow_quarter_circle(keep_speed=False)
    f = figures(before, after, np.arange(before.n_characters), source, target)
    assert_targets(f, keep_speed=False)
    assert np.array_equal(after.times, before.times)
    # Side by side stays side by side; a lane 1.6 m in from the middle walks 4% slower.
    assert 0.95 <= f["pairs"][0] and f["pairs"][1] <= 1.05, f
    assert 0.95 <= f["speed"][0] and f["speed"][1] <= 1.05, f


def test_keep_speed_shears_the_block_as_lanes_of_different_length_take():
    """Each walker keeping its own speed: the inner lanes get ahead by the difference of
    their arc lengths (0.8 m between lanes x pi / 2), so pairs that walked side by side
    part, while everyone's nearest neighbour stays near."""
    *_, before, after, source, target = follow_quarter_circle()
    f = figures(before, after, np.arange(before.n_characters), source, target)
    end = after.times[after.offsets[1:] - 1].reshape(8, 5)
    # The inner lane (left, y = +1.6) arrives first: each walker turns through 57.2 m of
    # the 40 m radius, 1.6 m further in (the front rank's walk ends 0.1% past the arc).
    turned = 1.3 * 44.0 / RADIUS
    assert np.allclose(end[1:, 2] - end[1:, 4], 1.6 * turned / 1.3, atol=0.01)
    assert f["pairs"][1] > 1.4 and f["neighbours"][1] < 1.1


# -- the zara01 S ------------------------------------------------------------------------------
def test_a_zara01_group_follows_a_drawn_s():
    session = zara_group_session()
    cage = session.cage("g")
    source = group_centreline(session.scene, cage)
    stroke = drawn_s(source)
    target = Curve.from_points(stroke, "to").smoothed(0.5)
    result, before, after = one_step(session, cage="g", to=stroke.tolist(), smooth=0.5)
    f = figures(before, after, GROUP, source, target)
    assert_targets(f)
    assert 0.6 < result["edge_ratio_range"][0] and result["edge_ratio_range"][1] < 1.5
    # The others stay where they were.
    others = np.setdiff1d(np.arange(before.n_points), cage.point_indices)
    assert np.array_equal(after.points[others], before.points[others])
    assert np.array_equal(after.times[others], before.times[others])
    # Real walkers sway: the S moves each of them up to a metre aside.
    moved = np.hypot(*(after.points[cage.point_indices] - before.points[cage.point_indices]).T)
    assert 0.8 < moved.max() < 1.5


def test_following_the_centreline_itself_changes_nothing():
    session = zara_group_session()
    source = group_centreline(session.scene, session.cage("g"))
    before = session.scene.copy()
    session.run("follow", cage="g", to=source.points.tolist(), mapping="length")
    index = session.cage("g").point_indices
    assert np.abs(session.scene.points[index] - before.points[index]).max() < 1e-9
    assert np.abs(session.scene.times[index] - before.times[index]).max() < 1e-9


# -- mapping, from, padding ------------------------------------------------------------------
def test_length_mapping_keeps_metres_and_goes_on_straight_past_the_end():
    """Onto a 30 m line north: metres along are kept, and the walk's last 32.8 m go on
    past the line's end in its direction."""
    session = block_session()
    before = session.scene.copy()
    session.run("follow", cage="c1", to=[[0, 0], [0, 30]], mapping="length", keep_speed=False)
    # A quarter turn to the left about the rear rank's start, exactly.
    p = before.points
    assert np.abs(session.scene.points - np.c_[-p[:, 1], p[:, 0]]).max() < 1e-9


def test_proportional_mapping_fits_the_walk_to_the_curve():
    session = block_session()
    before = session.scene.copy()
    result = session.run("follow", cage="c1", to=[[0, 0], [0, 31.4]], keep_speed=False,
                         mapping="proportional")
    assert result["scale"] == pytest.approx(0.5)
    p = before.points
    assert np.abs(session.scene.points - np.c_[-p[:, 1], 0.5 * p[:, 0]]).max() < 1e-9
    assert edge_ratios(session.cage("c1")).min() == pytest.approx(0.5, abs=0.02)


def test_a_drawn_from_curve_is_followed_instead_of_the_centreline():
    """``from`` along the block's right-hand lane: the walkers' offsets are taken from it."""
    session = block_session()
    before = session.scene.copy()
    session.run("follow", cage="c1", **{"from": [[0, -1.6], [62.8, -1.6]]},
                to=[[0, -1.6], [62.8, -1.6]], mapping="length")
    assert np.abs(session.scene.points - before.points).max() < 1e-9
    session.undo()
    session.run("follow", cage="c1", **{"from": [[0, -1.6], [62.8, -1.6]]},
                to=[[0, 0], [62.8, 0]], mapping="length", keep_speed=False)
    assert np.abs(session.scene.points - (before.points + [0, 1.6])).max() < 1e-9


def test_the_padding_blends_where_paths_leave_the_cage():
    """march: a cage over the middle of the walk; frames at padding 0 keep their place
    and time bit for bit, frames at padding 1 are on the map, time keeps increasing."""
    scene = load_scene(SAMPLE_SCENES / "march.crowd")
    session = EditSession(scene, EditParams(padding_depth=4.0))
    session.lasso([[20, -5], [35, -5], [35, 5], [20, 5]], cage_id="c1")
    cage = session.cage("c1")
    gamma, index = cage.padding, cage.point_indices
    assert (gamma == 0).any() and (gamma == 1).any() and ((gamma > 0) & (gamma < 1)).any()
    source = group_centreline(session.scene, cage)
    a = np.linspace(0, np.radians(20), 21)
    start = source.points[0]
    to = np.c_[start[0] + 45 * np.sin(a), start[1] + 45 * (1 - np.cos(a))]
    _, before, after = one_step(session, "script", cage="c1", to=to.tolist())
    assert np.array_equal(after.points[index][gamma == 0], before.points[index][gamma == 0])
    assert np.array_equal(after.times[index][gamma == 0], before.times[index][gamma == 0])
    target = Curve.from_points(to, "to")
    s, d = source.project(before.points[index])
    on_map = target.place(s * target.length / source.length, d)
    assert np.abs(after.points[index][gamma == 1] - on_map[gamma == 1]).max() < 1e-9
    outside = np.setdiff1d(np.arange(before.n_points), index)
    assert np.array_equal(after.points[outside], before.points[outside])
    assert (np.diff(after.times)[np.diff(after.point_character()) == 0] > 0).all()


def test_the_boundary_is_refined_where_the_curve_bends_its_edges():
    """A 3.5 m edge on a 10 m radius bends 0.15 m off its chord: it is split, the rest
    shape too, and every walker stays inside the mapped cage, which a drag then takes."""
    session = block_session()
    a = np.linspace(0, np.pi / 2, 46)
    to = np.vstack([np.c_[np.linspace(0, 20, 5)[:-1], np.zeros(4)],
                    np.c_[20 + 10 * np.sin(a), 10 - 10 * np.cos(a)],
                    np.c_[np.full(4, 30.0), np.linspace(10, 45, 5)[1:]]])
    old = session.cage("c1")
    result, before, after = one_step(session, cage="c1", to=to.tolist(), mapping="length")
    cage = session.cage("c1")
    assert result["refined"] == len(cage.boundary) - len(old.boundary) > 0
    assert len(cage.vertices) == len(cage.deformed) and len(cage.boundary) <= 400
    assert np.array_equal(cage.rest, old.rest) and np.array_equal(cage.padding, old.padding)
    # Split at midpoints: the rest outline is the old one.
    assert shapely.Polygon(cage.boundary).symmetric_difference(
        shapely.Polygon(old.boundary)).area < 1e-9
    assert np.allclose(cage.mvc @ cage.boundary, cage.rest, atol=1e-9)
    inside = shapely.Polygon(cage.current_boundary)
    p = session.scene.points[cage.point_indices]
    assert shapely.contains_xy(inside, p[:, 0], p[:, 1]).all()
    assert 0.6 < edge_ratios(cage).min() and edge_ratios(cage).max() < 1.4
    session.drag("c1", [{"point": p[500].tolist(), "to": (p[500] + [0.3, 0.3]).tolist()}])
    assert session.release("c1")["landing"]["fraction"] > 0.99


def test_a_followed_cage_is_saved_and_loaded_exactly(tmp_path):
    session = block_session()
    a = np.linspace(0, np.pi / 2, 46)
    to = np.vstack([np.c_[np.linspace(0, 20, 5)[:-1], np.zeros(4)],
                    np.c_[20 + 10 * np.sin(a), 10 - 10 * np.cos(a)]])
    session.run("follow", cage="c1", to=to.tolist(), mapping="length")
    save_scene(session.scene, tmp_path / "followed.crowd")
    loaded = load_scene(tmp_path / "followed.crowd")
    cage, back = session.cage("c1"), loaded.cages[0]
    assert np.array_equal(back.deformed, cage.deformed) and np.array_equal(back.boundary, cage.boundary)
    assert np.abs(back.mvc - cage.mvc).max() < 1e-12
    assert np.array_equal(loaded.points, session.scene.points)
    assert np.array_equal(loaded.times, session.scene.times)


def test_a_script_gives_what_the_session_gives():
    first, second = block_session(), block_session()
    to = quarter_circle(left=False).tolist()
    result = first.run("follow", cage="c1", to=to, keep_speed=True, mapping="length")
    report = run_script(second, check_script({"ops": [
        {"op": "follow", "cage": "c1", "to": to, "keep_speed": True, "mapping": "length",
         "note": "ignored"},
        {"op": "undo"}, {"op": "redo"}]}))
    assert records_equal(first.scene, second.scene)
    assert report[0]["result"] == result
    assert report[0]["quality"]["time_monotonic"]
    assert operations()["follow"].field("to").required


# -- bad input ---------------------------------------------------------------------------------
def _refused(session, **fields):
    """``follow`` refused by the session and by a script in one line each, the scene
    and the history (redo too) as they were; the session's message."""
    before = session.scene.copy()
    history = (session.history.labels(), session.history.can_redo)
    with pytest.raises(SceneError) as info:
        session.run("follow", **fields)
    message = str(info.value)
    assert message and "\n" not in message
    assert records_equal(session.scene, before)
    assert (session.history.labels(), session.history.can_redo) == history
    with pytest.raises(ScriptError) as script:
        run_script(session, [{"op": "follow", **fields}])
    assert "\n" not in str(script.value) and str(script.value).startswith("op 0 (follow): ")
    assert records_equal(session.scene, before)
    return message


@pytest.fixture(scope="module")
def refusing():
    """A block session with a step to undo and one to redo (both must survive)."""
    session = block_session()
    session.run("follow", cage="c1", to=[[0, 0], [62.8, 0]])
    session.run("follow", cage="c1", to=[[0, 0], [62.8, 1]])
    session.undo()
    return session


@pytest.mark.parametrize("fields, says", [
    ({"to": [[0, 0]]}, r"follow: to: a curve needs at least 2 points, got 1"),
    ({"to": []}, r"to: must be a list of 1 to 100,000 \[x, y\] points"),
    ({"to": [[0, 0], [float("nan"), 3]]}, r"to: coordinates must be finite"),
    ({"to": [[0, 0], [float("inf"), 3]]}, r"to: coordinates must be finite"),
    ({"to": [[0, 0], [30, 0], [30, 20], [15, -10]]},
     r"follow: to: the curve crosses itself near \(20\.00, 0\.00\)"),
    ({"to": [[0, 0], [30, 0], [30, 30], [0, 0]]}, r"follow: to: the curve closes on itself"),
    ({"to": [[5, 5], [5, 5], [5, 5]]}, r"follow: to: the curve has zero length"),
    ({"to": quarter_circle(radius=1.5).tolist()},
     r"follow: to: turns too tightly for the group at \d+\.\d m along it \(radius 1\.50 m "
     r"there; the group reaches 1\.60 m to its left\)"),
    ({"to": quarter_circle(radius=4.0).tolist(), "mapping": "length"},
     r"follow: the cage's boundary would shrink to 0\.\d\dx its rest length \d+\.\d m along "
     r"'to' \(edge ratio range 0\.5-2\); draw a gentler curve there"),
    ({"to": [[0, 0], [300, 0]]}, r"stretch to 4\.\d\dx .* or use mapping 'length'"),
    ({"to": [[0, 0], [62.8, 0]], "from": [[0, 0], [0, 0]]}, r"follow: from: the curve has zero length"),
    ({"to": [[0, 0], [62.8, 0]], "mapping": "arc"}, r"mapping: must be one of proportional, length"),
    ({"to": [[0, 0], [62.8, 0]], "smooth": -1}, r"smooth: must be a number in \[0, 1000\]"),
    ({"to": [[0, 0], [2e6, 0]]}, r"to: coordinates must lie within \+-1e\+06"),
])
def test_bad_curves_are_refused_in_one_line(refusing, fields, says):
    assert re.search(says, _refused(refusing, cage="c1", **fields))


def turtle(parts, step=0.25):
    """A curve from the origin heading +x, as ``(length, radius)`` pieces: straight for
    radius 0, else turning left (radius > 0) or right (< 0)."""
    points, heading = [np.zeros(2)], 0.0
    for length, radius in parts:
        n = int(np.ceil(length / step))
        for _ in range(n):
            heading += length / n / radius if radius else 0.0
            points.append(points[-1] + length / n * np.array([np.cos(heading), np.sin(heading)]))
    return np.array(points)


def test_a_curve_that_comes_back_within_the_cage_is_refused_where_it_does(refusing):
    """A light bulb: out 5 m, a 7 m loop, and back 2.06 m beside the way out.  It turns
    gently enough for the cage, and crosses nothing, but the cage would lie over itself."""
    a = np.radians(55)
    bulb = turtle([(5, 0), (7 * a, -7), (7 * (np.pi + 2 * a), 7), (7 * a, -7), (5, 0)])
    assert shapely.LineString(bulb).is_simple
    message = _refused(refusing, cage="c1", to=bulb.tolist())
    assert re.fullmatch(r"follow: the cage would overlap itself: 'to' comes back within the "
                        r"group's reach \(.+ meets .+\); draw its legs further apart", message)


def test_a_temporal_cage_is_refused():
    session = zara_group_session()
    session.lasso([[0, -0.5], [20, -0.5], [20, 2.5], [0, 2.5]], space="temporal", cage_id="t")
    message = _refused(session, cage="t", to=[[0, 0], [1, 1]])
    assert message == ("follow: cage 't' is temporal: follow moves points in space (convert "
                       "it to a spatial cage first)")


def test_keep_speed_refuses_time_running_backwards_naming_the_track():
    """A cage over the middle of the march with a 0.5 m padding, stretched 1.8x: its
    walkers would need 9 s more inside, which 0.5 m of padding cannot give back."""
    scene = load_scene(SAMPLE_SCENES / "march.crowd")
    session = EditSession(scene, EditParams(padding_depth=0.5))
    session.lasso([[20, -5], [35, -5], [35, 5], [20, 5]], cage_id="c1")
    start = group_centreline(session.scene, session.cage("c1")).points[0]
    to = [start.tolist(), (start + [27.0, 0]).tolist()]
    message = _refused(session, cage="c1", to=to)
    assert message.startswith("follow: keep_speed: track of character ")
    assert "(id " in message and "time would run backwards at frame" in message
    assert message.endswith("try keep_speed false or a deeper padding")
    session.run("follow", cage="c1", to=to, keep_speed=False)     # without: fine


def _report():
    """The figures the README quotes (``python tests/test_follow.py``)."""
    for keep_speed in (True, False):
        *_, before, after, source, target = follow_quarter_circle(keep_speed=keep_speed)
        print(f"block on a quarter circle, keep_speed={keep_speed}:",
              figures(before, after, np.arange(before.n_characters), source, target))
    session = zara_group_session()
    source = group_centreline(session.scene, session.cage("g"))
    stroke = drawn_s(source)
    before = session.scene.copy()
    result = session.run("follow", cage="g", to=stroke.tolist(), smooth=0.5)
    print("zara01 group on a drawn S:", result,
          figures(before, session.scene, GROUP, source, Curve.from_points(stroke).smoothed(0.5)))


if __name__ == "__main__":
    _report()
