"""Full-body motion following paths and time tracks: gait analysis, heading, time warp, foot IK."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from crowdcage_app.edit.session import EditSession
from crowdcage_app.motion.attach import attach_clip, load_clip
from crowdcage_app.motion.follow import MotionError, evaluate, foot_sliding, pose_at, poses
from crowdcage_app.motion.gait import Gait, GaitError, LoopedClip, analyse_clip
from crowdcage_app.scene.quaternions import slerp
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.model import Scene
from crowdcage_app.scene.validate import validate

from conftest import BVH, SAMPLE_SCENES
from test_edit_drag import box, s_curve_handles

WALK = "bandai1_walk_normal_001.bvh"
SAMPLE_CHARACTERS = np.linspace(0, 199, 8).astype(int)


@pytest.fixture(scope="module")
def walk():
    return load_clip(BVH / WALK)


def walkers(paths, fps=30.0):
    """A scene of characters on the given ``(points (q, 2), times (q,))`` tracks."""
    sizes = [len(p) for p, _ in paths]
    return validate(Scene(names=[f"w{k}" for k in range(len(paths))], ids=np.arange(len(paths)) * 7,
                          fps=np.full(len(paths), fps), offsets=np.concatenate([[0], np.cumsum(sizes)]),
                          points=np.concatenate([p for p, _ in paths]),
                          times=np.concatenate([t for _, t in paths])))


def line(direction, speed=1.3, seconds=10.0, fps=30.0, start=(0.0, 0.0)):
    t = np.arange(0, seconds, 1 / fps)
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return np.asarray(start) + speed * t[:, None] * d, t


def circle(radius=4.0, speed=1.3, seconds=20.0, fps=30.0):
    t = np.arange(0, seconds, 1 / fps)
    a = speed * t / radius
    return radius * np.stack([np.cos(a), np.sin(a)], axis=1), t


def ground(bvh_xz):
    """BVH ground coordinates (X, Z) back to the scene plane (x, y)."""
    return np.stack([bvh_xz[..., 0], -bvh_xz[..., 1]], axis=-1)


def foot_directions(p, legs):
    """Scene-plane unit vectors ankle -> toe of the planted feet, and the times they are planted."""
    vectors, which = [], []
    for leg in range(2):
        planted = p.contacts[:, leg]
        toe, ankle = (p.positions[planted][:, legs[leg, k], [0, 2]] for k in (3, 2))
        v = ground(toe - ankle)
        vectors.append(v / np.linalg.norm(v, axis=1, keepdims=True))
        which.append(np.flatnonzero(planted))
    return np.concatenate(vectors), np.concatenate(which)


# -- gait analysis ---------------------------------------------------------------------
@pytest.mark.parametrize("name, legs, speed", [
    ("bandai1_walk_normal_001.bvh", ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"), (1.1, 1.5)),
    ("bandai2_walk_normal_001.bvh", ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"), (1.0, 1.4)),
    ("bandai1_walk-left_normal_001.bvh", ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"), (1.0, 1.4)),
    ("bandai2_run_normal_001.bvh", ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"), (3.0, 5.0)),
    ("cmu_scaled_131_01.bvh", ("LeftHip", "LeftKnee", "LeftAnkle", "LeftToe"), (1.0, 1.5)),
    ("cmu_131_02.bvh", ("LeftHip", "LeftKnee", "LeftAnkle", "LeftToe"), (0.2, 0.5)),
])
def test_gait_of_real_clips(name, legs, speed):
    clip = analyse_clip(load_clip(BVH / name))
    gait, loop = Gait.of(clip), LoopedClip.build(clip)
    joints = clip.meta["joints"]
    assert tuple(joints[j] for j in gait.legs[0]) == legs
    assert speed[0] <= loop.speed <= speed[1], loop.speed
    stride = clip.meta["gait"]["stride"]
    assert 0.8 * stride <= loop.period <= 2.6 * stride
    planted = gait.contacts[gait.loop[0]:gait.loop[1]]
    assert ((0.1 < planted.mean(axis=0)) & (planted.mean(axis=0) < 0.7)).all()
    # The loop closes: the last key frame is the first again (rotations up to sign).
    dots = np.abs(np.sum(loop.rotations[-1] * loop.rotations[0], axis=-1))
    assert dots.min() > 1 - 1e-9
    assert np.allclose(loop.translations[-1], loop.translations[0], atol=1e-9)


@pytest.mark.parametrize("name, message", [
    ("bandai1_respond_normal_001.bvh", "not a locomotion clip"),  # standing gesture
    ("bandai1_run_normal_001.bvh", "too short to loop"),          # 0.8 s, one step per foot
])
def test_clips_that_cannot_loop_a_walk_are_refused(walk, name, message):
    scene = walkers([line((1, 0))])
    with pytest.raises(GaitError, match=message):
        attach_clip(scene, load_clip(BVH / name))
    assert scene.clips == [] and (scene.clip_index == -1).all()


# -- attaching -----------------------------------------------------------------------------
def test_attach_stores_the_clip_once_with_deterministic_phases(tmp_path, walk):
    scene = walkers([line((1, 0), start=(0, k)) for k in range(6)])
    assert attach_clip(scene, walk) == 0
    assert len(scene.clips) == 1 and (scene.clip_index == 0).all()
    loop = LoopedClip.build(scene.clips[0])
    assert ((scene.clip_phase >= loop.start) & (scene.clip_phase < loop.start + loop.period)).all()
    assert len(np.unique(np.round(scene.clip_phase, 6))) == 6
    again = walkers([line((1, 0), start=(0, k)) for k in range(6)])
    attach_clip(again, walk)
    assert np.array_equal(again.clip_phase, scene.clip_phase)
    save_scene(scene, tmp_path / "s.crowd")
    loaded = load_scene(tmp_path / "s.crowd")
    a, b = pose_at(scene, 3, 4.2), pose_at(loaded, 3, 4.2)
    assert np.array_equal(a.positions, b.positions)


def test_poses_need_a_clip(walk):
    scene = walkers([line((1, 0)), line((0, 1))])
    with pytest.raises(MotionError, match="has no clip"):
        pose_at(scene, 0, 1.0)
    attach_clip(scene, walk, characters=[1])
    assert set(poses(scene, [1.0])) == {0}
    with pytest.raises(MotionError, match="character 0 .* has no clip"):
        poses(scene, [1.0], characters=[0, 1])


# -- following paths ------------------------------------------------------------------------
@pytest.mark.parametrize("direction", [(1, 0), (0, 1), (-1, 2)])
def test_straight_path_walks_straight(walk, direction):
    scene = walkers([line(direction)])
    attach_clip(scene, walk)
    times = scene.track(0)
    p = evaluate(scene, np.zeros(len(times), dtype=int), times)
    legs = Gait.of(scene.clips[0]).legs
    hips = ground(p.positions[:, 1, [0, 2]])  # Bandai: joint 1 (Hips) carries the travel
    d = np.asarray(direction) / np.linalg.norm(direction)
    offset = hips - scene.path(0)
    lateral = offset @ np.array([-d[1], d[0]])
    assert np.abs(lateral).max() < 0.08 and np.abs(offset @ d).max() < 0.1  # the clip's own sway
    heights = p.positions[:, 1, 1]
    assert 0.8 < heights.min() and heights.max() < 1.0  # Y up, metres
    feet, _ = foot_directions(p, legs)
    assert (feet @ d).mean() > 0.97 and (feet @ d).min() > 0.85


def test_circle_turns_with_the_path(walk):
    scene = walkers([circle()])
    attach_clip(scene, walk)
    times = scene.track(0)
    p = evaluate(scene, np.zeros(len(times), dtype=int), times)
    feet, frames = foot_directions(p, Gait.of(scene.clips[0]).legs)
    angle = 1.3 * times[frames] / 4.0
    tangent = np.stack([-np.sin(angle), np.cos(angle)], axis=1)
    cos = np.einsum("ij,ij->i", feet, tangent)
    assert cos.mean() > 0.97 and cos.min() > 0.85
    # That held at every contact of the 20 s walk, a full circle (6.5 rad) and more.
    radius = np.linalg.norm(ground(p.positions[:, 1, [0, 2]]), axis=1)
    assert np.abs(radius - 4.0).max() < 0.1


def test_faster_walker_plays_the_clip_faster(walk):
    scene = walkers([line((1, 0), speed=1.0), line((1, 0), speed=2.0, start=(0, 3))])
    attach_clip(scene, walk)
    t = np.array([2.0, 2.1])
    advance = [np.diff(evaluate(scene, [c, c], t).clip_time)[0] for c in (0, 1)]
    period = LoopedClip.build(scene.clips[0]).period
    rate = [np.mod(a, period) / 0.1 for a in advance]
    speed = LoopedClip.build(scene.clips[0]).speed
    assert rate[0] == pytest.approx(1.0 / speed) and rate[1] == pytest.approx(2.0 / speed)


def test_stretched_time_track_plays_the_clip_slower(walk):
    scene = walkers([line((1, 0)), line((0, 1), start=(5, 0))])
    attach_clip(scene, walk)
    slow = scene.copy()
    rows = slow.frames(0)
    slow.times[rows] = slow.times[rows][0] + 2.0 * (slow.times[rows] - slow.times[rows][0])
    t = np.linspace(0.5, 9.0, 40)
    first = np.zeros(40, dtype=int)
    before, after = evaluate(scene, first, t), evaluate(slow, first, 2 * t)
    assert np.allclose(after.clip_time, before.clip_time) and np.allclose(after.positions, before.positions)
    halfway = evaluate(slow, np.zeros(40, dtype=int), t)
    assert not np.allclose(halfway.clip_time, before.clip_time)
    # Character 1 is untouched by the edit.
    assert np.array_equal(evaluate(slow, np.ones(40, dtype=int), t).positions,
                          evaluate(scene, np.ones(40, dtype=int), t).positions)


def test_slerp_matches_scipy():
    keys = Rotation.random(2, random_state=3)
    w = np.linspace(0, 1, 9)
    ours = slerp(np.tile(keys[0].as_quat(), (9, 1)), np.tile(keys[1].as_quat(), (9, 1)), w)
    theirs = Slerp([0, 1], keys)(w)
    assert (Rotation.from_quat(ours).inv() * theirs).magnitude().max() < 1e-12


# -- edits and foot sliding ----------------------------------------------------------------
@pytest.fixture(scope="module", params=[WALK, "cmu_scaled_131_01.bvh"])
def march_s_curve(request):
    """The march with a clip, and the same scene after the S-curve edit (with its session)."""
    scene = load_scene(SAMPLE_SCENES / "march.crowd")
    attach_clip(scene, load_clip(BVH / request.param))
    original = scene.copy()
    session = EditSession(scene)
    cage = session.lasso(box(original))
    session.drag(cage, s_curve_handles(original))
    session.release(cage)
    return request.param, original, session


def test_poses_follow_an_edit_as_it_lands(march_s_curve):
    _, original, session = march_s_curve
    c = int(SAMPLE_CHARACTERS[3])
    edited = pose_at(session.scene, c, 9.0)
    assert np.abs(edited.positions - pose_at(original, c, 9.0).positions).max() > 0.5
    assert session.undo()
    assert np.array_equal(pose_at(session.scene, c, 9.0).positions, pose_at(original, c, 9.0).positions)
    assert session.redo()
    assert np.array_equal(pose_at(session.scene, c, 9.0).positions, edited.positions)


def test_foot_ik_removes_sliding_on_the_s_curve(march_s_curve):
    name, _, session = march_s_curve
    scene = session.scene
    legs = Gait.of(scene.clips[0]).legs
    times = np.arange(0.0, 20.0, 1 / 30)
    naive = poses(scene, times, SAMPLE_CHARACTERS, ik=False)[0]
    planted = poses(scene, times, SAMPLE_CHARACTERS, ik=True)[0]
    before, after = foot_sliding(naive, legs[:, 2]), foot_sliding(planted, legs[:, 2])
    print(f"{name}: ankle sliding {before:.4f} -> {after:.4f} m/s "
          f"({100 * (1 - after / before):.1f}% less); toes {foot_sliding(naive, legs[:, 3]):.4f} -> "
          f"{foot_sliding(planted, legs[:, 3]):.4f} m/s")
    assert after <= 0.2 * before, (before, after)
    # IK keeps the bones and the way the knee bends.
    for hip, knee, ankle, _ in legs:
        for a, b in ((hip, knee), (knee, ankle)):
            bone = lambda p: np.linalg.norm(p.positions[..., a, :] - p.positions[..., b, :], axis=-1)
            assert np.allclose(bone(planted), bone(naive), atol=1e-9)
        bend = lambda p: np.cross(p.positions[..., knee, :] - p.positions[..., hip, :],
                                  p.positions[..., ankle, :] - p.positions[..., hip, :])
        same_way = np.einsum("...i,...i->...", bend(planted), bend(naive))
        assert (same_way >= -1e-9).all()
    # Away from contacts the pose is the naive one.
    free = ~(planted.contacts.any(axis=-1))
    assert np.abs(planted.positions[free] - naive.positions[free]).max() < 0.2
