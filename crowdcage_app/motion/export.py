"""Export the characters' edited full-body motion: one BVH per character, or a USD stage.

Both exports sample each character from the first to the last reference time of its
track at its own frame rate (``scene.fps``) or :data:`MIN_RATE`, whichever is higher
(pedestrian data at 2.5 Hz would make a jerky skeleton), pose it with
:func:`.follow.evaluate` (feet planted with IK), and write metres, Y up.

BVH (:func:`export_bvh`)
    One file per character in a folder, named after the character (characters'
    names with anything but letters, digits, ``.``, ``-`` and ``_`` replaced by
    ``_``; a clash or an empty name gets the id appended).  The clip's hierarchy is
    kept; the root gets ``Xposition Yposition Zposition`` and three rotation
    channels (it carries the character's place and heading), a joint with one or two
    rotation channels gets all three, and the values are in metres.  Characters
    without a clip are skipped; a scene where no character has one is refused.
USD (:func:`export_usd`, needs ``usd-core``)
    A stage (``.usda`` text, or ``.usdc`` / ``.usd`` binary) with ``upAxis = Y``,
    ``metersPerUnit = 1`` and ``timeCodesPerSecond`` the highest sampling rate.
    Under ``/Crowd`` each character with a clip is a ``SkelRoot`` holding a
    ``Skeleton`` (joints, rest and bind transforms) and a ``SkelAnimation``
    (``Motion``) with one time sample of joint translations and rotations per frame.
    A character without a clip is an ``Xform`` whose ``translate`` and ``rotateY``
    follow its path: a scene without clips exports its crowd as moving markers.

Either way a bad output path gives one :class:`MotionExportError` line and nothing is
written: the BVH files go to a temporary folder beside the target and are moved into
place only when all of them are complete; the USD stage is written atomically.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..scene.atomic import atomic_write
from ..scene.bvh import POSITION_CHANNELS, ROTATION_CHANNELS, Bvh, format_bvh, rotation_order
from ..scene.model import Scene, SceneError
from ..scene.paths import tangents
from ..scene.usd_import import USD_ID_KEY, USD_NAME_KEY, USD_SUFFIXES
from .follow import Poses, evaluate
from .kinematics import euler_degrees

MIN_RATE = 30.0  # frames per second of exported full-body motion, at least


class MotionExportError(SceneError):
    """Motion cannot be exported; the one-line message names the path or the problem."""


def export_rate(scene: Scene, c: int) -> float:
    """Frames per second at which character ``c`` is exported."""
    return max(float(scene.fps[c]), MIN_RATE)


def character_times(scene: Scene, c: int) -> np.ndarray:
    """``(T,)`` reference times of character ``c``'s exported frames over its track."""
    track = scene.track(c)
    step = 1.0 / export_rate(scene, c)
    count = int(np.floor((track[-1] - track[0]) / step + 1e-9)) + 1
    return track[0] + step * np.arange(count)


def safe_names(names: list[str], ids: np.ndarray, pattern: str = r"[^A-Za-z0-9._-]+",
               lead: str = "") -> list[str]:
    """Unique, sanitised versions of ``names``.

    Parameters
    ----------
    names : list of str, length K
    ids : (K,) int64
        Appended (``_<id>``) to a name that is empty or clashes, ignoring case
        (so the files are distinct on case-insensitive file systems too).
    pattern : str
        Runs of characters matching this regular expression become ``_``.
    lead : str
        Put before a name that does not start with a letter or ``_`` (USD prim names).

    Returns
    -------
    list of str
    """
    clean = [re.sub(pattern, "_", n).strip("._") for n in names]
    clean = [c if not lead or re.match(r"[A-Za-z_]", c) else lead + c for c in clean]
    counts: dict[str, int] = {}
    for c in clean:
        counts[c.lower()] = counts.get(c.lower(), 0) + 1
    out = [c if c and counts[c.lower()] == 1 else f"{c or lead or 'character'}_{int(i)}"
           for c, i in zip(clean, ids)]
    if len({o.lower() for o in out}) != len(out):  # an appended id met an existing name
        out = [f"{o}_{k}" for k, o in enumerate(out)]
    return out


# -- BVH --------------------------------------------------------------------------------
def export_channels(channels: list[list[str]]) -> list[list[str]]:
    """Channel lists for exported motion (see module docstring)."""
    out = []
    for j, chans in enumerate(channels):
        order = rotation_order(chans)
        missing = [a + "rotation" for a in "ZXY" if order and a not in order]
        if j == 0:
            rotations = ([c for c in chans if c in ROTATION_CHANNELS]
                         or ["Zrotation", "Xrotation", "Yrotation"])
            out.append(list(POSITION_CHANNELS) + rotations + missing)
        else:
            out.append(list(chans) + missing)
    return out


def poses_to_bvh(source: Bvh, poses: Poses, frame_time: float) -> Bvh:
    """A BVH in metres holding ``poses`` (leading shape ``(T,)``) on ``source``'s skeleton."""
    channels = export_channels(source.channels)
    columns = []
    for j, chans in enumerate(channels):
        order = rotation_order(chans)
        euler = euler_degrees(poses.rotations[:, j], order) if order else None
        for name in chans:
            if name in POSITION_CHANNELS:
                columns.append(poses.translations[:, j, POSITION_CHANNELS.index(name)])
            else:
                columns.append(euler[:, order.index(name[0])])
    offsets = source.offsets * source.unit_scale
    offsets[0] = 0.0  # the root's position channels say where it is
    return Bvh(names=list(source.names), parents=source.parents.copy(), offsets=offsets,
               channels=channels, end_parents=source.end_parents.copy(),
               end_offsets=source.end_offsets * source.unit_scale, frame_time=frame_time,
               motion=np.stack(columns, axis=1), units="m", unit_scale=1.0)


def character_bvh(scene: Scene, c: int, ik: bool = True) -> Bvh:
    """Character ``c``'s edited motion as a BVH in metres (see module docstring)."""
    times = character_times(scene, c)
    poses = evaluate(scene, np.full(len(times), c), times, ik=ik)
    source = Bvh.from_clip(scene.clips[int(scene.clip_index[c])])
    return poses_to_bvh(source, poses, 1.0 / export_rate(scene, c))


def export_bvh(scene: Scene, folder: str | os.PathLike, ik: bool = True) -> list[Path]:
    """Write one BVH per character with a clip into ``folder`` (created if missing).

    Returns
    -------
    list of Path
        The files written, in character order.

    Raises
    ------
    MotionExportError
        No character has a clip, ``folder`` is a file or its parent folder is missing,
        or writing fails; no file is left behind in ``folder`` then.
    """
    target = Path(folder)
    if target.exists() and not target.is_dir():
        raise MotionExportError(f"cannot write BVH files into {target}: it is a file, not a folder")
    parent = target.absolute().parent
    if not parent.is_dir():
        raise MotionExportError(f"cannot write {target}: folder {parent} does not exist")
    chosen = np.flatnonzero(scene.clip_index >= 0)
    if len(chosen) == 0:
        raise MotionExportError("the scene has no clips, so there is no full-body motion to "
                                "export as BVH: attach one (crowdcage import ... --clip WALK.bvh)")
    names = safe_names([scene.names[c] for c in chosen], scene.ids[chosen])
    try:
        work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise MotionExportError(f"cannot write {target}: {exc.strerror or exc}") from None
    try:
        for c, name in zip(chosen, names):
            (work / f"{name}.bvh").write_text(format_bvh(character_bvh(scene, int(c), ik)))
        # mkdtemp makes the folder private (0700); give it the mode a plain mkdir would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(work, 0o777 & ~umask)
        if not target.exists():
            os.rename(work, target)
        else:
            for name in names:
                os.replace(work / f"{name}.bvh", target / f"{name}.bvh")
            work.rmdir()
    except OSError as exc:
        shutil.rmtree(work, ignore_errors=True)
        raise MotionExportError(f"cannot write {target}: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return [target / f"{name}.bvh" for name in names]


# -- USD --------------------------------------------------------------------------------
def _rest_matrices(source: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Local and world rest transforms ``(J, 4, 4)`` (USD row-vector layout), metres."""
    local = np.broadcast_to(np.eye(4), (source.n_joints, 4, 4)).copy()
    local[:, 3, :3] = source.offsets * source.unit_scale
    world = local.copy()
    for j, p in enumerate(source.parents.tolist()):
        if p >= 0:
            world[j, 3, :3] += world[p, 3, :3]
    return local, world


def _joint_paths(source: Bvh) -> list[str]:
    """UsdSkel joint tokens: ``Hips``, ``Hips/Spine``, ... with valid identifiers."""
    names = safe_names(source.names, np.arange(source.n_joints), r"[^A-Za-z0-9_]+", lead="j_")
    paths: list[str] = []
    for j, p in enumerate(source.parents.tolist()):
        paths.append(names[j] if p < 0 else f"{paths[p]}/{names[j]}")
    return paths


def export_usd(scene: Scene, path: str | os.PathLike, ik: bool = True) -> dict[str, int]:
    """Write the crowd's motion to a USD stage (see module docstring).

    Returns
    -------
    dict
        ``{"skeletons": ..., "transforms": ...}``: characters written with their clip,
        and as moving transforms only.

    Raises
    ------
    MotionExportError
        usd-core is missing, the suffix is not ``.usda``/``.usdc``/``.usd``, or the file
        cannot be written (nothing is left at ``path`` then).
    """
    target = Path(path)
    if target.suffix.lower() not in USD_SUFFIXES:
        raise MotionExportError(f"cannot write {target}: a USD stage needs the suffix "
                                f"{', '.join(USD_SUFFIXES)}")
    if target.is_dir():
        raise MotionExportError(f"cannot write {target}: it is a folder")
    if not target.absolute().parent.is_dir():
        raise MotionExportError(f"cannot write {target}: folder {target.absolute().parent} "
                                f"does not exist")
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        raise MotionExportError("USD export needs the usd-core package (pip install usd-core)") from None
    rate = max((export_rate(scene, c) for c in range(scene.n_characters)), default=MIN_RATE)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(rate)
    if scene.n_points:
        stage.SetStartTimeCode(float(scene.times.min()) * rate)
        stage.SetEndTimeCode(float(scene.times.max()) * rate)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Crowd").GetPrim())
    names = safe_names(scene.names, scene.ids, r"[^A-Za-z0-9_]+", lead="c_")
    heading = tangents(scene.points, scene.offsets)
    counts = {"skeletons": 0, "transforms": 0}
    for c, name in enumerate(names):
        if scene.clip_index[c] >= 0:
            _usd_skeleton(stage, f"/Crowd/{name}", scene, c, rate, ik)
            counts["skeletons"] += 1
        else:
            _usd_transform(stage, f"/Crowd/{name}", scene, c, rate, heading[scene.frames(c)])
            counts["transforms"] += 1
        # The prim name is the character's made safe; its own name and id go back to a
        # USD import from here (the id as text: customData would store an int in 32 bits).
        prim = stage.GetPrimAtPath(f"/Crowd/{name}")
        prim.SetCustomDataByKey(USD_NAME_KEY, scene.names[c])
        prim.SetCustomDataByKey(USD_ID_KEY, str(int(scene.ids[c])))
    _export_layer(stage.GetRootLayer(), target)
    return counts


def _usd_skeleton(stage, where: str, scene: Scene, c: int, rate: float, ik: bool) -> None:
    """A SkelRoot at ``where`` with character ``c``'s skeleton and animation."""
    from pxr import Usd, UsdSkel, Vt

    source = Bvh.from_clip(scene.clips[int(scene.clip_index[c])])
    times = character_times(scene, c)
    poses = evaluate(scene, np.full(len(times), c), times, ik=ik)
    joints = _joint_paths(source)
    root = UsdSkel.Root.Define(stage, where)
    skeleton = UsdSkel.Skeleton.Define(stage, f"{where}/Skeleton")
    local, world = _rest_matrices(source)
    skeleton.CreateJointsAttr(joints)
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(local))
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(world))
    motion = UsdSkel.Animation.Define(stage, f"{where}/Motion")
    motion.CreateJointsAttr(joints)
    motion.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(np.ones((source.n_joints, 3), dtype=np.float16)))
    translations, rotations = motion.CreateTranslationsAttr(), motion.CreateRotationsAttr()
    for k, t in enumerate(times.tolist()):
        code = Usd.TimeCode(t * rate)
        translations.Set(Vt.Vec3fArray.FromNumpy(poses.translations[k].astype(np.float32)), code)
        rotations.Set(Vt.QuatfArray.FromNumpy(poses.rotations[k].astype(np.float32)), code)
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([motion.GetPath()])
    UsdSkel.BindingAPI.Apply(root.GetPrim()).CreateSkeletonRel().SetTargets([skeleton.GetPath()])


def _usd_transform(stage, where: str, scene: Scene, c: int, rate: float,
                   heading: np.ndarray) -> None:
    """An Xform following character ``c``'s path; ``heading (q, 2)`` its path tangents."""
    from pxr import Gf, Usd, UsdGeom

    xform = UsdGeom.Xform.Define(stage, where)
    move, turn = xform.AddTranslateOp(), xform.AddRotateYOp()
    rows = scene.frames(c)
    # Heading about +Y from +Z (BVH/USD forward) to the tangent; scene (x, y) is (X, -Z).
    yaw = np.degrees(np.arctan2(heading[:, 0], -heading[:, 1]))
    for (x, y), t, a in zip(scene.points[rows].tolist(), scene.times[rows].tolist(), yaw.tolist()):
        code = Usd.TimeCode(t * rate)
        move.Set(Gf.Vec3d(x, 0.0, -y), code)
        turn.Set(float(a), code)


def _export_layer(layer, target: Path) -> None:
    """Write ``layer`` to ``target`` atomically, in the format its suffix names.

    USD picks text or binary by file name and writes only to files, so the layer is
    exported into a scratch folder and its bytes go through :func:`atomic_write`.
    """
    with tempfile.TemporaryDirectory() as scratch:
        staged = Path(scratch) / f"stage{target.suffix.lower()}"
        if not layer.Export(str(staged)):
            raise MotionExportError(f"cannot write {target}: USD could not export the stage")
        data = staged.read_bytes()
    atomic_write(target, lambda fh: fh.write(data), MotionExportError)
