"""Exporting edited full-body motion: BVH per character, USD stage, the CLI, bad outputs."""

import json
import os

import numpy as np
import pytest

from crowdcage_app.cli import main
from crowdcage_app.edit.session import EditSession
from crowdcage_app.motion.attach import attach_clip, load_clip
from crowdcage_app.motion.export import (MotionExportError, character_times, export_bvh, export_usd,
                                         safe_names)
from crowdcage_app.motion.follow import evaluate
from crowdcage_app.motion.kinematics import forward_kinematics, local_pose
from crowdcage_app.scene.bvh import read_bvh
from crowdcage_app.scene.csv_export import export_csv
from crowdcage_app.scene.fileformat import load_scene, save_scene
from crowdcage_app.scene.model import Scene
from crowdcage_app.scene.validate import validate

from conftest import BVH, SAMPLE_SCENES
from test_edit_drag import box, s_curve_handles

WALK = BVH / "bandai1_walk_normal_001.bvh"
CHOSEN = [0, 41, 87, 120, 199]


def subset(scene, chosen):
    """The characters ``chosen`` of ``scene`` (paths, clips and phases; no interactions)."""
    rows = [scene.frames(c) for c in chosen]
    part = Scene(names=[scene.names[c] for c in chosen], ids=scene.ids[chosen].copy(),
                 fps=scene.fps[chosen].copy(),
                 offsets=np.concatenate([[0], np.cumsum([r.stop - r.start for r in rows])]),
                 points=np.concatenate([scene.points[r] for r in rows]),
                 times=np.concatenate([scene.times[r] for r in rows]),
                 clips=list(scene.clips), clip_index=scene.clip_index[chosen].copy(),
                 clip_phase=scene.clip_phase[chosen].copy())
    return validate(part)


@pytest.fixture(scope="module")
def edited():
    """Five walkers of the march after the S-curve edit, with the Bandai walk attached."""
    scene = load_scene(SAMPLE_SCENES / "march.crowd")
    attach_clip(scene, load_clip(WALK))
    session = EditSession(scene)
    cage = session.lasso(box(scene))
    original = scene.copy()
    session.drag(cage, s_curve_handles(original))
    session.release(cage)
    return subset(session.scene, CHOSEN)


def path_at(scene, c, times):
    """Character ``c``'s path point at reference ``times``, ``(T, 2)``."""
    track, path = scene.track(c), scene.path(c)
    return np.stack([np.interp(times, track, path[:, 0]), np.interp(times, track, path[:, 1])], axis=1)


def test_exported_bvh_roots_follow_the_edited_paths(tmp_path, edited):
    files = export_bvh(edited, tmp_path / "bvh")
    assert [f.name for f in files] == [f"ped_{i:04d}.bvh" for i in CHOSEN]
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "bvh").stat().st_mode & 0o777 == 0o777 & ~umask  # as mkdir makes it
    for c, path in enumerate(files):
        bvh = read_bvh(path)
        times = character_times(edited, c)
        assert bvh.units == "m" and bvh.n_frames == len(times) and bvh.frame_time == pytest.approx(1 / 30)
        _, positions = forward_kinematics(bvh.parents, *local_pose(bvh))
        # The root (Bandai's joint_Root, on the ground under the hips) is on the edited path.
        root = positions[:, 0]
        scene_xy = np.stack([root[:, 0], -root[:, 2]], axis=1)
        assert np.abs(scene_xy - path_at(edited, c, times)).max() < 0.02
        assert np.abs(root[:, 1]).max() < 0.02 and 0.8 < positions[:, 1, 1].min()  # Y up, metres
        # And the whole skeleton is the edited, foot-planted motion.
        expected = evaluate(edited, np.full(len(times), c), times).positions
        assert np.abs(positions - expected).max() < 1e-5


def test_bvh_export_into_an_existing_folder_and_names(tmp_path, edited):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("x")
    scene = subset(edited, [0, 1])
    scene.names = ["walker/one", "walker one"]
    files = export_bvh(scene, tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        ["keep.txt"] + [f.name for f in files])
    assert len({f.name for f in files}) == 2 and all("/" not in f.stem for f in files)
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


def test_safe_names():
    assert safe_names(["ped 1", "a/b", "", "A_B", "x.y"], np.array([1, 2, 3, 4, 5])) == [
        "ped_1", "a_b_2", "character_3", "A_B_4", "x.y"]
    assert safe_names(["1", "1"], np.array([8, 9]), r"[^A-Za-z0-9_]+", lead="c_") == ["c_1_8", "c_1_9"]


def test_usd_stage_has_one_animated_skeleton_per_character(tmp_path, edited):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom, UsdSkel

    out = tmp_path / "crowd.usda"
    assert export_usd(edited, out) == {"skeletons": len(CHOSEN), "transforms": 0}
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 30.0
    prims = stage.GetPrimAtPath("/Crowd").GetChildren()
    assert [p.GetName() for p in prims] == [f"ped_{i:04d}" for i in CHOSEN]
    for c, prim in enumerate(prims):
        assert prim.IsA(UsdSkel.Root)
        motion = UsdSkel.Animation(prim.GetChild("Motion"))
        times = character_times(edited, c)
        samples = motion.GetRotationsAttr().GetTimeSamples()
        assert len(samples) == len(times) == len(motion.GetTranslationsAttr().GetTimeSamples())
        assert np.allclose(samples, times * 30.0)
        skeleton = UsdSkel.Skeleton(prim.GetChild("Skeleton"))
        assert list(skeleton.GetJointsAttr().Get()) == list(motion.GetJointsAttr().Get())
        source = UsdSkel.BindingAPI(skeleton.GetPrim()).GetAnimationSourceRel()
        assert source.GetTargets() == [motion.GetPath()]
        # The root joint walks the edited path.
        root = np.array([motion.GetTranslationsAttr().Get(t)[0] for t in samples[::30]])
        scene_xy = np.stack([root[:, 0], -root[:, 2]], axis=1)
        assert np.abs(scene_xy - path_at(edited, c, times[::30])).max() < 0.02


def test_scene_without_clips(tmp_path, edited):
    bare = subset(edited, [0, 1, 2])
    bare.clips, bare.clip_index = [], np.full(3, -1)
    with pytest.raises(MotionExportError, match="the scene has no clips"):
        export_bvh(bare, tmp_path / "bvh")
    assert list(tmp_path.iterdir()) == []
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    assert export_usd(bare, tmp_path / "markers.usda") == {"skeletons": 0, "transforms": 3}
    stage = Usd.Stage.Open(str(tmp_path / "markers.usda"))
    for c, prim in enumerate(stage.GetPrimAtPath("/Crowd").GetChildren()):
        ops = UsdGeom.Xform(prim).GetOrderedXformOps()
        assert [op.GetOpName() for op in ops] == ["xformOp:translate", "xformOp:rotateY"]
        assert len(ops[0].GetTimeSamples()) == len(bare.track(c))


@pytest.mark.parametrize("target, message", [
    ("missing/out", "does not exist"), ("a-file", "it is a file"),
])
def test_bad_bvh_output_is_refused_and_writes_nothing(tmp_path, edited, target, message):
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(MotionExportError, match=message) as info:
        export_bvh(edited, tmp_path / target)
    assert "\n" not in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.parametrize("target, message", [
    ("missing/out.usda", "does not exist"), ("out.txt", "needs the suffix"),
    ("folder.usda", "it is a folder"),
])
def test_bad_usd_output_is_refused_and_writes_nothing(tmp_path, edited, target, message):
    (tmp_path / "folder.usda").mkdir()
    with pytest.raises(MotionExportError, match=message):
        export_usd(edited, tmp_path / target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.usda"]


# -- command line -------------------------------------------------------------------------------
def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def walkers_csv(tmp_path, edited):
    path = tmp_path / "walkers.csv"
    export_csv(edited, path)
    return path


def test_import_with_clip_and_export_bvh_and_usd(tmp_path, capsys, walkers_csv):
    scene_path = tmp_path / "walkers.crowd"
    code, out, err = run(capsys, "import", walkers_csv, "-o", scene_path, "--clip", WALK)
    assert code == 0, err
    assert "clip 'bandai1_walk_normal_001': 22 joints, 30 fps, units cm, loop of" in err
    code, out, _ = run(capsys, "info", scene_path, "--json")
    assert json.loads(out)["clips"] == 1
    scene = load_scene(scene_path)
    assert len(scene.clips) == 1 and (scene.clip_index == 0).all()
    assert len(np.unique(scene.clip_phase)) == len(CHOSEN)
    code, out, err = run(capsys, "export", scene_path, "--format", "bvh", "-o", tmp_path / "bvh")
    assert code == 0 and f"{len(CHOSEN)} BVH files" in out, err
    # The CSV kept the march's names (labels), so the files are named after them.
    march = load_scene(SAMPLE_SCENES / "march.crowd")
    names = safe_names([march.names[i] for i in CHOSEN], march.ids[CHOSEN])
    assert sorted(p.name for p in (tmp_path / "bvh").iterdir()) == sorted(f"{n}.bvh" for n in names)
    pytest.importorskip("pxr")
    code, out, err = run(capsys, "export", scene_path, "--format", "usd", "-o", tmp_path / "walkers.usda")
    assert code == 0 and f"{len(CHOSEN)} skeletons" in out, err
    from pxr import Usd

    stage = Usd.Stage.Open(str(tmp_path / "walkers.usda"))
    assert len(stage.GetPrimAtPath("/Crowd").GetChildren()) == len(CHOSEN)


def _bad_clip(tmp_path):
    text = WALK.read_text().splitlines()
    broken = tmp_path / "broken.bvh"
    broken.write_text("\n".join(text[:200]))
    return broken


@pytest.mark.parametrize("case, needle", [
    ("truncated clip", "broken.bvh line"), ("missing clip", "nope.bvh"),
    ("standing clip", "not a locomotion clip"),
])
def test_bad_clip_fails_the_import_with_one_line(tmp_path, capsys, walkers_csv, case, needle):
    clip = {"truncated clip": _bad_clip(tmp_path), "missing clip": tmp_path / "nope.bvh",
            "standing clip": BVH / "bandai1_respond_normal_001.bvh"}[case]
    out = tmp_path / "out.crowd"
    code, _, err = run(capsys, "import", walkers_csv, "-o", out, "--clip", clip)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert needle in err and not out.exists()


def test_bvh_export_of_a_scene_without_clips_fails(tmp_path, capsys, walkers_csv):
    scene_path = tmp_path / "bare.crowd"
    assert run(capsys, "import", walkers_csv, "-o", scene_path, "-q")[0] == 0
    code, _, err = run(capsys, "export", scene_path, "--format", "bvh", "-o", tmp_path / "bvh")
    assert code == 1 and len(err.strip().splitlines()) == 1 and "no clips" in err
    assert not (tmp_path / "bvh").exists()
    code, _, err = run(capsys, "export", scene_path, "--format", "bvh", "-o", tmp_path / "no" / "bvh")
    assert code == 1 and "does not exist" in err
    saved = tmp_path / "saved.crowd"
    save_scene(load_scene(scene_path), saved)
    code, _, err = run(capsys, "export", saved, "--format", "usd", "-o", saved)
    assert code == 1 and "is the input file" in err
