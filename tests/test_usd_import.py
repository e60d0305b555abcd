"""USD import: exported crowds come back with their paths, times, names and clips; foreign
stages are read in their own axes and units; broken stages fail with one line."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from crowdcage_app.cli import main
from crowdcage_app.motion.attach import attach_clip, describe_clip, load_clip
from crowdcage_app.motion.export import character_bvh, character_times, export_usd, safe_names
from crowdcage_app.motion.follow import evaluate
from crowdcage_app.motion.kinematics import local_pose
from crowdcage_app.scene.bvh import Bvh
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.importers import detect_format, import_trajectories
from crowdcage_app.scene.model import SceneError
from crowdcage_app.scene import quaternions, usd_clip, usd_import
from crowdcage_app.scene.validate import validate

from conftest import BVH, SAMPLE_SCENES, TRAJECTORIES
from test_motion_export import subset

pxr = pytest.importorskip("pxr")
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt  # noqa: E402

WALK = BVH / "bandai1_walk_normal_001.bvh"
CMU = BVH / "cmu_scaled_131_01.bvh"


# -- reading stages with usd-core itself ---------------------------------------------------
def translate_samples(stage_path):
    """``{prim name: (codes (T,), translate (T, 3))}`` of every Xform under /Crowd."""
    stage = Usd.Stage.Open(str(stage_path))
    out = {}
    for prim in stage.GetPrimAtPath("/Crowd").GetChildren():
        if prim.IsA(UsdGeom.Xform) and not prim.IsA(UsdSkel.Root):
            attr = prim.GetAttribute("xformOp:translate")
            codes = attr.GetTimeSamples()
            out[prim.GetName()] = (np.array(codes), np.array([attr.Get(c) for c in codes]))
    return out


def joint_samples(stage_path):
    """``{prim name: (codes (T,), rotations (T, J, 4), translations (T, J, 3))}`` of every
    SkelRoot's animation, as stored (float32)."""
    stage = Usd.Stage.Open(str(stage_path))
    out = {}
    for prim in stage.GetPrimAtPath("/Crowd").GetChildren():
        if prim.IsA(UsdSkel.Root):
            motion = UsdSkel.Animation(prim.GetChild("Motion"))
            rot, tr = motion.GetRotationsAttr(), motion.GetTranslationsAttr()
            codes = rot.GetTimeSamples()
            out[prim.GetName()] = (np.array(codes),
                                   np.array([np.array(rot.Get(c)) for c in codes]),
                                   np.array([np.array(tr.Get(c)) for c in codes]))
    return out


def rotation_error(a, b):
    """Largest angle (radians) between quaternions ``a`` and ``b`` ``(..., 4)``."""
    ra = Rotation.from_quat(np.asarray(a, dtype=np.float64).reshape(-1, 4))
    rb = Rotation.from_quat(np.asarray(b, dtype=np.float64).reshape(-1, 4))
    return float((ra.inv() * rb).magnitude().max())


# -- scenes -------------------------------------------------------------------------------
def with_times(scene, c, times):
    """``scene`` with character ``c``'s time track replaced by ``times``."""
    out = scene.copy()
    out.times = out.times.copy()
    out.times[out.frames(c)] = times
    return validate(out)


@pytest.fixture(scope="module")
def markers(tmp_path_factory):
    """Real zara01 walkers (obsmat, 2.5 Hz) plus one at 50 fps and one with edited,
    non-uniform times, exported as moving transforms (no clips): the stage runs at 50."""
    zara = import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt", format="obsmat").scene
    chosen = [int(c) for c in np.argsort(-np.diff(zara.offsets))[:8]]
    scene = subset(zara, chosen)
    track = scene.track(1)
    fast = np.arange(len(track)) / 50.0 + 3.0
    scene = with_times(scene, 1, fast)
    scene.fps[1] = 50.0
    rng = np.random.default_rng(5)
    track = scene.track(2)
    steps = np.diff(track) * rng.uniform(0.3, 1.7, len(track) - 1)
    scene = with_times(scene, 2, track[0] + np.concatenate([[0.0], np.cumsum(steps)]))
    scene.names[3] = "12.2"          # a split track's name: not a valid prim name
    path = tmp_path_factory.mktemp("markers") / "markers.usda"
    assert export_usd(scene, path) == {"skeletons": 0, "transforms": len(chosen)}
    return scene, path


@pytest.fixture(scope="module")
def walkers(tmp_path_factory):
    """Three march walkers with the Bandai walk (travel on Hips) and two zara walkers
    with the CMU walk, exported as skeletons at 30 fps."""
    march = load_scene(SAMPLE_SCENES / "march.crowd")
    attach_clip(march, load_clip(WALK))
    zara = load_scene(SAMPLE_SCENES / "zara.crowd")
    attach_clip(zara, load_clip(CMU))
    folder = tmp_path_factory.mktemp("walkers")
    out = []
    for name, scene, chosen in (("march", march, [0, 41, 120]), ("zara", zara, [0, 50])):
        part = subset(scene, chosen)
        path = folder / f"{name}.usdc"
        export_usd(part, path)
        out.append((part, path))
    return out


# -- moving transforms ----------------------------------------------------------------------
def test_markers_round_trip_exactly(markers):
    scene, path = markers
    result = import_trajectories(path)
    back = result.scene
    assert detect_format(path) == "usd" and back.metadata["format"] == "usd"
    assert back.metadata["time_codes_per_second"] == 50.0
    assert back.n_characters == scene.n_characters
    # Positions bit for bit; times as the stage says (time code / 50), which is the
    # original within one unit in the last place (a code can stand for two doubles).
    assert np.array_equal(back.points, scene.points) and np.array_equal(back.offsets, scene.offsets)
    assert np.abs(back.times - scene.times).max() <= 4 * np.spacing(np.abs(scene.times).max())
    stage = translate_samples(path)
    prims = safe_names(scene.names, scene.ids, r"[^A-Za-z0-9_]+", lead="c_")
    assert list(stage) == prims
    for c, prim in enumerate(prims):
        codes, translate = stage[prim]
        assert np.array_equal(back.track(c), codes / 50.0)
        assert np.array_equal(back.path(c), np.stack([translate[:, 0], -translate[:, 2]], axis=1))
    # The prim names are made safe ("12.2" -> "12_2"); the export's customData gives
    # the names and ids back as they were.
    assert prims[3] == "c_12_2" and back.names == scene.names and back.names[3] == "12.2"
    assert np.array_equal(back.ids, scene.ids)
    assert back.fps[0] == 2.5 and back.fps[1] == 50.0
    assert any("names and ids as the export kept them" in w for w in result.warnings)


def restamped(source, target, change):
    """A copy of the stage at ``source`` with ``change(prims)`` applied to /Crowd's children."""
    stage = Usd.Stage.Open(str(source))
    change(stage.GetPrimAtPath("/Crowd").GetChildren())
    stage.GetRootLayer().Export(str(target))
    return target


@pytest.mark.parametrize("case", ["one prim without", "two prims with one id", "an id not a number"])
def test_names_come_from_the_prims_unless_every_character_kept_its_own(markers, tmp_path, case):
    scene, path = markers

    def change(prims):
        if case == "one prim without":
            prims[5].ClearCustomDataByKey("crowdcage:id")
        elif case == "two prims with one id":
            prims[5].SetCustomDataByKey("crowdcage:id", prims[4].GetCustomDataByKey("crowdcage:id"))
        else:
            prims[5].SetCustomDataByKey("crowdcage:id", "1e3")

    result = import_trajectories(restamped(path, tmp_path / "changed.usda", change))
    back = result.scene
    assert back.names[3] == "12_2" and back.names[:3] == scene.names[:3] == ["8", "90", "76"]
    assert np.array_equal(np.delete(back.ids, 3), np.delete(scene.ids, 3))
    assert any("names are the prim names" in w for w in result.warnings)


def test_markers_reexport_writes_the_same_stage(markers, tmp_path):
    _, path = markers
    back = import_trajectories(path).scene
    again = tmp_path / "again.usda"
    export_usd(back, again)
    first, second = translate_samples(path), translate_samples(again)
    assert first.keys() == second.keys()
    for name in first:
        assert np.array_equal(first[name][0], second[name][0])
        assert np.array_equal(first[name][1], second[name][1])


def test_hermes_markers_round_trip(tmp_path):
    """16 fps HERMES data, exported at 30 time codes per second, comes back bit for bit."""
    lines = (TRAJECTORIES / "hermes_juelich" / "uo-180-180-180.txt").read_text().splitlines()
    source = tmp_path / "hermes.txt"
    source.write_text("\n".join(lines[:3000]) + "\n")
    scene = import_trajectories(source, format="hermes").scene
    stage = tmp_path / "hermes.usdc"
    export_usd(scene, stage)
    back = import_trajectories(stage).scene
    assert np.array_equal(back.points, scene.points) and np.array_equal(back.times, scene.times)
    assert np.array_equal(back.ids, scene.ids) and (back.fps == 16.0).all()


# -- skeletons --------------------------------------------------------------------------------
def test_skeleton_paths_are_the_root_joints_at_the_exported_times(walkers):
    for scene, path in walkers:
        back = import_trajectories(path).scene
        stage = joint_samples(path)
        assert back.names == scene.names    # from the customData: "ped 0000", not "ped_0000"
        assert np.array_equal(back.ids, scene.ids)
        for c, name in enumerate(back.names):
            codes, _, translations = stage[name.replace(" ", "_")]     # its prim
            # The stage holds the character at its export times, nothing else.
            assert np.array_equal(back.track(c), character_times(scene, c))
            assert np.array_equal(back.track(c) * 30.0, codes)
            root = translations[:, 0].astype(np.float64)
            assert np.array_equal(back.path(c), np.stack([root[:, 0], -root[:, 2]], axis=1))
            # The stage has no path: the root joint is the path point (float32) where the
            # clip's root stays put (Bandai: travel on Hips), and sways about it where the
            # root is the travel joint (CMU).
            track, p = scene.track(c), scene.path(c)
            expected = np.stack([np.interp(back.track(c), track, p[:, k]) for k in range(2)],
                                axis=1)
            assert np.abs(back.path(c) - expected).max() < (1e-5 if path.stem == "march" else 0.1)
            assert back.fps[c] == 30.0


def test_reexport_gives_the_same_joints(walkers, tmp_path):
    for k, (_, path) in enumerate(walkers):
        back = import_trajectories(path).scene
        assert (back.clip_index == np.arange(back.n_characters)).all()
        again = tmp_path / f"again{k}.usda"
        assert export_usd(back, again)["skeletons"] == back.n_characters
        first, second = joint_samples(path), joint_samples(again)
        for name, (codes, rotations, translations) in first.items():
            codes2, rotations2, translations2 = second[name]
            assert np.array_equal(codes, codes2)
            assert rotation_error(rotations, rotations2) < 1e-6      # float32 rounding
            assert np.abs(translations - translations2).max() < 1e-6


def test_the_rebuilt_clip_is_a_bvh_clip_that_saves_and_exports(walkers, tmp_path):
    scene, path = walkers[0]
    back = import_trajectories(path).scene
    clip = back.clips[0]
    bvh = Bvh.from_clip(clip)
    assert bvh.names[:2] == ["joint_Root", "Hips"] and len(bvh.names) == 22
    assert bvh.channels[0][:3] == ["Xposition", "Yposition", "Zposition"]
    assert bvh.channels[1][:3] == ["Xposition", "Yposition", "Zposition"]   # Hips travel
    assert bvh.channels[2] == ["Zrotation", "Xrotation", "Yrotation"]
    assert "22 joints" in describe_clip(clip)
    saved = tmp_path / "back.crowd"
    save_scene(back, saved)
    loaded = load_scene(saved)
    # The BVH export of the import matches the BVH export of the original (float32 apart).
    for c in range(scene.n_characters):
        a, b = character_bvh(scene, c), character_bvh(loaded, c)
        assert a.n_frames == b.n_frames and a.names[:2] == b.names[:2]
        ra, ta = local_pose(a)
        rb, tb = local_pose(b)
        assert rotation_error(ra, rb) < 1e-6 and np.abs(ta - tb).max() < 1e-5


def test_the_clip_follows_an_edit_of_the_imported_path(walkers):
    """Played by distance walked: a character slowed to half speed takes twice as long."""
    _, path = walkers[0]
    back = import_trajectories(path).scene
    times = back.track(0)
    slow = with_times(back, 0, times[0] + 2.0 * (times - times[0]))
    a = evaluate(back, np.zeros(len(times), dtype=np.int64), times)
    b = evaluate(slow, np.zeros(len(times), dtype=np.int64), slow.track(0))
    assert rotation_error(a.rotations, b.rotations) < 1e-9


def test_import_with_a_clip_and_the_cli(walkers, tmp_path, capsys):
    _, path = walkers[1]
    out = tmp_path / "zara.crowd"
    assert main(["import", str(path), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "skeleton animations attached as clips" in err
    assert len(load_scene(out).clips) == 2
    # --clip gives every character the given walk instead.
    assert main(["import", str(path), "-o", str(out), "--clip", str(WALK), "-q"]) == 0
    scene = load_scene(out)
    assert len(scene.clips) == 3 and (scene.clip_index == 2).all()
    assert main(["import", str(path), "-o", str(out), "--format", "usd", "--dt", "0.1"]) == 1
    assert "takes no dt" in capsys.readouterr().err


# -- foreign stages -------------------------------------------------------------------------
def foreign_stage(path):
    """A Z-up stage in centimetres at 24 fps: a walker under an offset group, a moving
    mesh, a spinning prop and a camera (neither is a character), and a three-joint
    skeleton whose root walks along +Y while its knee bends."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24)
    group = UsdGeom.Xform.Define(stage, "/World/People")
    group.AddTranslateOp().Set(Gf.Vec3d(100.0, 200.0, 0.0))
    walker = UsdGeom.Xform.Define(stage, "/World/People/walker")
    move = walker.AddTranslateOp()
    for code in range(0, 48, 4):
        move.Set(Gf.Vec3d(10.0 * code, 5.0 * code, 0.0), code)
    ball = UsdGeom.Sphere.Define(stage, "/World/ball")
    ball_move = ball.AddTranslateOp()
    ball_move.Set(Gf.Vec3d(0, 0, 0), 0)
    ball_move.Set(Gf.Vec3d(0, 300, 0), 24)
    prop = UsdGeom.Xform.Define(stage, "/World/prop")
    spin = prop.AddRotateZOp()
    spin.Set(0.0, 0)
    spin.Set(90.0, 24)
    camera = UsdGeom.Camera.Define(stage, "/World/camera")
    dolly = camera.AddTranslateOp()
    dolly.Set(Gf.Vec3d(0, 0, 0), 0)
    dolly.Set(Gf.Vec3d(500, 0, 0), 24)
    root = UsdSkel.Root.Define(stage, "/World/robot")
    skeleton = UsdSkel.Skeleton.Define(stage, "/World/robot/skel")
    joints = ["hip", "hip/knee", "hip/knee/foot"]
    rest = [Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, 90)),
            Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, -45)),
            Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, -45))]
    skeleton.CreateJointsAttr(joints)
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray(rest))
    anim = UsdSkel.Animation.Define(stage, "/World/robot/anim")
    anim.CreateJointsAttr(joints)
    for code in range(25):
        bend = Gf.Rotation(Gf.Vec3d(1, 0, 0), 40.0 * np.sin(code / 4.0)).GetQuat()
        turn = Gf.Rotation(Gf.Vec3d(0, 0, 1), 2.0 * code).GetQuat()
        shin = Gf.Vec3f(0, 0, -45)
        anim.GetTranslationsAttr().Set(
            Vt.Vec3fArray([Gf.Vec3f(3.0 * code, 6.0 * code, 90), shin, shin]), code)
        # The foot turned 90 degrees about X: gimbal lock for a ZXY channel order.
        flat = Gf.Rotation(Gf.Vec3d(1, 0, 0), 90.0).GetQuat()
        anim.GetRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(turn), Gf.Quatf(bend),
                                                   Gf.Quatf(flat)]), code)
    anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 3))
    source = UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel()
    source.SetTargets([anim.GetPath()])
    UsdSkel.BindingAPI.Apply(root.GetPrim()).CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    stage.GetRootLayer().Save()
    return path


def test_a_foreign_z_up_stage_in_centimetres(tmp_path):
    path = foreign_stage(tmp_path / "foreign.usda")
    result = import_trajectories(path)
    scene = result.scene
    assert scene.names == ["walker", "ball", "robot"]
    walker = np.array([[1.0 + 0.1 * code, 2.0 + 0.05 * code] for code in range(0, 48, 4)])
    assert np.abs(scene.path(0) - walker).max() < 1e-12
    assert np.abs(scene.track(0) - np.arange(0, 48, 4) / 24.0).max() < 1e-15
    assert np.abs(scene.path(1)[-1] - [0.0, 3.0]).max() < 1e-12
    robot = np.stack([0.03 * np.arange(25), 0.06 * np.arange(25)], axis=1)
    assert np.abs(scene.path(2) - robot).max() < 1e-6
    assert scene.metadata["up_axis"] == "Z" and scene.metadata["meters_per_unit"] == 0.01
    assert scene.fps.tolist() == [6.0, 1.0, 24.0] and len(scene.clips) == 1
    # The rebuilt clip puts every joint where the stage has it, in scene axes and metres.
    stage = Usd.Stage.Open(str(path))
    query = UsdSkel.Cache()
    query.Populate(UsdSkel.Root(stage.GetPrimAtPath("/World/robot")), Usd.PrimDefaultPredicate)
    skel = query.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/World/robot/skel")))
    channels = scene.clips[0].meta["channels"]
    assert channels[0][:3] == ["Xposition", "Yposition", "Zposition"]
    assert channels[1] == ["Zrotation", "Xrotation", "Yrotation"] and channels[2][0] != "Zrotation"
    poses = evaluate(scene, np.full(25, 2), scene.track(2))
    for code in range(25):
        world = np.array(skel.ComputeJointSkelTransforms(Usd.TimeCode(code)))[:, 3, :3] * 0.01
        want = np.stack([world[:, 0], world[:, 2], -world[:, 1]], axis=1)    # Z up -> Y up
        assert np.abs(poses.positions[code] - want).max() < 1e-6


def test_a_skeleton_that_stays_put_keeps_its_path_without_a_clip(tmp_path):
    path = foreign_stage(tmp_path / "foreign.usda")
    stage = Usd.Stage.Open(str(path))
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/World/robot/anim"))
    for code in range(25):
        anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 90), Gf.Vec3f(0, 0, -45),
                                                      Gf.Vec3f(0, 0, -45)]), code)
    stage.GetRootLayer().Save()
    result = import_trajectories(path)
    assert len(result.scene.clips) == 0 and (result.scene.path(2) == 0).all()
    assert any("does not move along the ground" in w for w in result.warnings)


# -- nothing to import, broken files ----------------------------------------------------------
def static_stage(path):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/World/box").AddTranslateOp().Set(Gf.Vec3d(1, 2, 3))
    stage.GetRootLayer().Save()
    return path


def test_a_stage_with_nothing_animated_fails_with_one_line(tmp_path, capsys):
    path = static_stage(tmp_path / "still.usda")
    with pytest.raises(usd_import.UsdImportError, match="nothing animated"):
        import_trajectories(path)
    out = tmp_path / "still.crowd"
    assert main(["import", str(path), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "still.usda" in err and "nothing animated" in err
    assert not out.exists()


def usda_with(tmp_path, name, header="", samples="0: (1, 0, 2), 10: (3, 0, 4)"):
    path = tmp_path / name
    path.write_text(f'#usda 1.0\n(\n{header}\n)\ndef Xform "Crowd"\n{{\n  def Xform "a"\n  {{\n'
                    f'    double3 xformOp:translate.timeSamples = {{ {samples} }}\n'
                    f'    uniform token[] xformOpOrder = ["xformOp:translate"]\n  }}\n}}\n')
    return path


def broken(tmp_path, case, markers):
    stage_bytes = markers[1].read_bytes()
    if case == "empty":
        (tmp_path / "s.usda").write_bytes(b"")
    elif case == "not usd":
        (tmp_path / "s.usda").write_text("frame id x y\n1 2 3 4\n")
    elif case == "a scene file":
        (tmp_path / "s.usd").write_bytes((SAMPLE_SCENES / "zara.crowd").read_bytes())
        return tmp_path / "s.usd"
    elif case == "truncated text":
        (tmp_path / "s.usda").write_bytes(stage_bytes[:len(stage_bytes) // 2])
    elif case == "truncated binary":
        stage = Usd.Stage.Open(str(markers[1]))
        stage.GetRootLayer().Export(str(tmp_path / "full.usdc"))
        data = (tmp_path / "full.usdc").read_bytes()
        (tmp_path / "s.usdc").write_bytes(data[:len(data) // 2])
        return tmp_path / "s.usdc"
    elif case == "nan":
        return usda_with(tmp_path, "s.usda", samples="0: (1, 0, 2), 10: (nan, 0, 4)")
    elif case == "huge":
        return usda_with(tmp_path, "s.usda", samples="0: (1, 0, 2), 10: (1e300, 0, 4)")
    elif case == "far future":
        return usda_with(tmp_path, "s.usda", samples="0: (1, 0, 2), 1e20: (3, 0, 4)")
    elif case == "zero rate":
        return usda_with(tmp_path, "s.usda", header="timeCodesPerSecond = 0")
    elif case == "negative units":
        return usda_with(tmp_path, "s.usda", header="metersPerUnit = -1")
    elif case == "x up":
        return usda_with(tmp_path, "s.usda", header='upAxis = "X"')
    return tmp_path / "s.usda"


@pytest.mark.parametrize("case, message", [
    ("empty", "is empty"), ("not usd", "not a readable USD stage"),
    ("a scene file", "not a readable USD stage"),
    ("truncated text", "not a readable USD stage \\(line \\d+, column \\d+: parse error"),
    ("truncated binary", "possibly truncated"),
    ("nan", "/Crowd/a: position .* at time code 10 is not finite"),
    ("huge", "is outside \\+-1e\\+06 m"), ("far future", "outside \\+-1e\\+07 s"),
    ("zero rate", "timeCodesPerSecond is 0.0"), ("negative units", "metersPerUnit is -1.0"),
    ("x up", "upAxis 'X' is neither Y nor Z"),
])
def test_broken_stages_fail_with_one_line(tmp_path, capsys, markers, case, message):
    path = broken(tmp_path, case, markers)
    with pytest.raises(SceneError, match=message) as info:
        import_trajectories(path, format="usd" if case == "a scene file" else "auto")
    assert "\n" not in str(info.value) and path.name in str(info.value)
    out = tmp_path / "out.crowd"
    assert main(["import", str(path), "-o", str(out), "--format", "usd"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and not out.exists()


def test_too_many_samples_are_refused_before_reading(tmp_path, markers, monkeypatch):
    monkeypatch.setattr(usd_import, "MAX_SAMPLES", 100)
    with pytest.raises(usd_import.UsdImportError, match="more than 100 time samples"):
        import_trajectories(markers[1])


def test_names_and_ids():
    names, ids, _ = usd_import._names_and_ids(["c_12", "c_12_2", "ped_0003", "walker",
                                               "a_7", "a_8", "c_2"])
    assert names == ["12", "12_2", "ped_0003", "walker", "a_7", "a_8", "2"]
    assert ids.tolist() == [12, 13, 3, 14, 7, 8, 2]


def test_key_frames_give_every_sample_back():
    """A sample sharing a key with the previous one (a slow walker) stays exact; two
    between the same pair of keys are approximate, and counted."""
    rng = np.random.default_rng(3)
    tau = np.cumsum(np.r_[0.0, rng.uniform(2.1, 3.0, 40)])       # in key steps
    tau[20] = np.floor(tau[19]) + 1.3                              # shares key with 19
    values = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.2, (41, 2, 3)), axis=0).reshape(
        -1, 3)).as_quat().reshape(41, 2, 4)
    count = int(tau[-1]) + 3
    i, w = np.floor(tau).astype(int), tau - np.floor(tau)
    for rotations, data in ((True, values), (False, values[..., :3] * 5.0)):
        keys, known, approximate = usd_clip._keys(data, tau, 1.0, count, rotations)
        keys = usd_clip._fill(keys, known, rotations)
        if rotations:
            back = quaternions.slerp(keys[i], keys[i + 1], w[:, None])
            assert rotation_error(back, data) < 1e-9
        else:
            back = keys[i] + w[:, None, None] * (keys[i + 1] - keys[i])
            assert np.abs(back - data).max() < 1e-9
        assert approximate == 0
    tau[21] = np.floor(tau[20]) + 0.9                              # between 20's keys
    assert usd_clip._keys(values, tau, 1.0, count, rotations=True)[2] == 1


def test_clips_too_big_for_the_budget(walkers, monkeypatch):
    _, path = walkers[0]
    full = sum(c.arrays["motion"].size for c in import_trajectories(path).scene.clips)
    monkeypatch.setattr(usd_import, "MAX_CLIP_VALUES", full // 2)
    result = import_trajectories(path)
    assert any("coarser grid" in w for w in result.warnings) and len(result.scene.clips) == 3
    monkeypatch.setattr(usd_import, "MAX_CLIP_VALUES", 1000)
    with pytest.raises(usd_import.UsdImportError, match="skeleton animations would need"):
        import_trajectories(path)
