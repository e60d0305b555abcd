"""Read a crowd back from a USD stage (``.usda``, ``.usdc``, ``.usd``; needs ``usd-core``).

What becomes a character (in stage order; nothing below a character is searched):

* a ``SkelRoot``: its path is the ground track of its skeleton's root joint in world
  space, sampled at the time codes of the skeleton animation (and of the transforms
  above it);
* a moving transform (a ``Xform``, or a geometric prim such as a ``Mesh``; not a
  camera or light) whose ``translate`` is time-sampled or whose world position
  changes: its path is its world position at its own time samples and its ancestors'.

Times are ``time code / timeCodesPerSecond``; for a skeleton, the exporter's sample
times ``first + k / fps`` where they give the same time codes (a code can stand for
two neighbouring doubles).  The ground plane follows the stage's ``upAxis``:
``(x, y) = (X, -Z)`` for Y up (what :func:`~crowdcage_app.motion.export.export_usd`
writes), ``(X, Y)`` for Z up, times ``metersPerUnit``.  Names are the prim names, less
the ``c_`` the exporter puts before a name that starts with a digit; a whole-number
name (imported data is named ``str(id)``), then a name ending in a number
(``ped_0012``, or ``name_<id>`` after a clash), gives that id when no other character
claims it; the others get fresh ids.  A character's ``fps`` is its sampling rate
(``(T - 1) / duration`` to 9 significant digits; the stage's rate for one sample).

A skeleton's animation is attached again, as a clip of its own, rebuilt so that
:func:`~crowdcage_app.motion.follow.evaluate` gives the stage's joint transforms back
at the stage's time samples (an export bakes path, heading, time warp and foot IK into
the joints, so the clip the stage was made from cannot be recovered):

* the skeleton (joint tokens, rest translations) becomes a BVH hierarchy in metres,
  Y up, joints depth first; the root has position channels, and so has every joint
  whose animated translation leaves its rest translation;
* the root's heading (from the path tangent, as ``evaluate`` turns it) and its place
  on the path are taken out, so the clip walks along +Z;
* the clip is parametrised by distance walked at the character's mean speed (the time
  warp of ``evaluate`` plays it back by distance), on a grid of key frames at most
  half the shortest step between samples apart (but no finer than
  :data:`MAX_OVERSAMPLE` keys per mean step, and coarser if all clips would exceed
  :data:`MAX_CLIP_VALUES`).  Each sample gets the two keys around it set on its local
  velocity, so interpolating them gives the sample exactly and the motion stays
  smooth; a slow sample that shares a key with the previous one extends the line
  (geodesic) through itself, still exact; two samples between the same two keys (a
  character all but standing while its pose changes) come back approximately, and a
  note counts them;
* the loop is the whole clip (``evaluate`` never wraps within the track) and no foot
  is ever planted, so ``evaluate`` adds no foot IK on top of the baked one.  The gait
  data is written in the layout :mod:`crowdcage_app.motion.gait` reads (``scene/``
  does not import ``motion/``).

A skeleton that never moves along the ground, has one sample or several root joints
keeps its path without a clip (a note says so).

Every error is one line naming the file: unreadable, empty or not USD, nothing
animated, a position or time not finite or out of range, a bad ``upAxis``,
``metersPerUnit`` or ``timeCodesPerSecond``, more than :data:`MAX_SAMPLES` samples or a
skeleton of more than :data:`MAX_JOINTS` joints (both counted before values are read).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .limits import COORDINATE_LIMIT, TIME_LIMIT
from .model import Scene, SceneError
from .usd_clip import (CLIP_VALUE_LIMIT, MAX_CLIP_VALUES, MAX_OVERSAMPLE, Skeleton, baked_clip,
                       clip_size, moving_joints)

USD_SUFFIXES = (".usda", ".usdc", ".usd")
#: The first bytes of a text (``#usda 1.0``) and of a binary (crate) USD layer.
USD_HEADERS = (b"#usda", b"PXR-USDC")
#: The customData key paths (``crowdcage`` -> ``name``, ``id``) where ``export_usd``
#: keeps a character's own name and its id (as text), which an import gives back when
#: every character has them.
USD_NAME_KEY, USD_ID_KEY = "crowdcage:name", "crowdcage:id"
#: The most path points (time samples over all characters) read from one stage.
MAX_SAMPLES = 5_000_000
#: The most joints of one skeleton that are rebuilt as a clip.
MAX_JOINTS = 1000
#: ``metersPerUnit`` and ``timeCodesPerSecond`` outside these are refused.
_UNIT_RANGE = (1e-9, 1e9)
_RATE_RANGE = (1e-6, 1e6)


class UsdImportError(SceneError):
    """A USD stage cannot be imported; the one-line message names the file."""


@dataclass
class _Frame:
    """How the stage's world maps to the scene: up axis, metres per unit, rate."""

    up: str
    meters: float
    rate: float

    def to_bvh(self) -> np.ndarray:
        """``(3, 3)`` row-vector basis change from stage axes to the BVH frame (Y up)."""
        if self.up == "Z":   # (X, Y, Z) -> (X, Z, -Y): scene (x, y) = (X, Y)
            return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
        return np.eye(3)


@dataclass
class _Track:
    """One character read from the stage, before it joins the scene.

    Attributes
    ----------
    prim : str
        Prim path, for messages.
    name : str
        Prim name.
    points : (T, 2) float64
    times : (T,) float64
    skeleton : Skeleton or None
    saved : (str, str) or None
        The name and id an export kept in the prim's customData.
    """

    prim: str
    name: str
    points: np.ndarray
    times: np.ndarray
    skeleton: Skeleton | None = None
    saved: tuple[str, str] | None = None


def is_usd(path: Path) -> bool:
    """Whether ``path`` is named or starts like a USD layer."""
    if path.suffix.lower() in USD_SUFFIXES:
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return False
    return any(head.startswith(h) for h in USD_HEADERS)


def read_usd(path: str | Path) -> tuple[Scene, list[str]]:
    """The crowd of a USD stage (see the module docstring).

    Returns
    -------
    scene : Scene
        Not validated yet: validate it.  ``metadata`` holds ``up_axis``,
        ``meters_per_unit`` and ``time_codes_per_second``.
    notes : list of str
        What the reader assumed or could not recover.

    Raises
    ------
    UsdImportError
    """
    label = str(path)
    stage, Tf = _open(Path(path), label)
    try:
        frame = _frame(stage, label)
        tracks, notes = _read_characters(stage, frame, label)
    except Tf.ErrorException as exc:   # a corrupt crate file fails when a value is read
        raise UsdImportError(f"{label}: cannot read the stage ({_tf_message(exc)})") from None
    scene, more = _make_scene(tracks, frame, Path(path).name)
    return scene, notes + more


# -- opening ----------------------------------------------------------------------------
def _open(path: Path, label: str):
    """The opened stage and ``pxr.Tf`` (for its exception type)."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise UsdImportError(f"cannot read {label}: {exc.strerror or exc}") from None
    if not path.is_file():
        raise UsdImportError(f"cannot read {label}: not a file")
    if size == 0:
        raise UsdImportError(f"{label} is empty")
    try:
        from pxr import Tf, Usd   # slow to import: only when a stage is read
    except ImportError:
        raise UsdImportError("USD import needs the usd-core package "
                             "(pip install usd-core)") from None
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        raise UsdImportError(f"{label}: not a readable USD stage ({_tf_message(exc)})") from None
    if stage is None:
        raise UsdImportError(f"{label}: not a readable USD stage")
    return stage, Tf


def _tf_message(exc: Exception) -> str:
    """The first USD error of ``exc`` in one printable line, without the C++ location."""
    text = str(exc).strip()
    blocks = [b for b in re.split(r"\s*Error in ", text) if b.strip()]
    first = blocks[0] if blocks else type(exc).__name__
    message = first.split(" : '", 1)[1].strip().rstrip("'").strip() if " : '" in first else first
    message = re.sub(r"pxrInternal_\w+?__pxrReserved__::", "", message)
    message = re.sub(r"^\S*?:(\d+):(\d+): ", r"line \1, column \2: ", message)
    return ascii(" ".join(message.split()))[1:-1][:200]


def _frame(stage, label: str) -> _Frame:
    from pxr import UsdGeom

    up = str(UsdGeom.GetStageUpAxis(stage))
    meters = float(UsdGeom.GetStageMetersPerUnit(stage))
    rate = float(stage.GetTimeCodesPerSecond())
    if up not in ("Y", "Z"):
        raise UsdImportError(f"{label}: upAxis {up!r} is neither Y nor Z")
    for name, value, (low, high) in (("metersPerUnit", meters, _UNIT_RANGE),
                                     ("timeCodesPerSecond", rate, _RATE_RANGE)):
        if not (low <= value <= high):   # False for NaN too
            raise UsdImportError(f"{label}: {name} is {value!r}, expected a number in "
                                 f"[{low:g}, {high:g}]")
    return _Frame(up, meters, rate)


# -- finding and reading characters -----------------------------------------------------
def _read_characters(stage, frame: _Frame, label: str) -> tuple[list[_Track], list[str]]:
    """Every character of the stage (module docstring), and notes."""
    from pxr import Usd, UsdGeom, UsdSkel

    tracks: list[_Track] = []
    notes: list[str] = []
    cache = UsdGeom.XformCache()
    budget = [MAX_SAMPLES]
    it = iter(Usd.PrimRange(stage.GetPseudoRoot()))
    for prim in it:
        if prim.IsA(UsdSkel.Root):
            it.PruneChildren()
            track = _read_skel_root(prim, frame, cache, budget, label, notes)
        elif _is_mover(prim):
            track = _read_mover(prim, frame, cache, budget, label)
            if track is not None:
                it.PruneChildren()
        else:
            continue
        if track is not None:
            saved = prim.GetCustomDataByKey(USD_NAME_KEY), prim.GetCustomDataByKey(USD_ID_KEY)
            if all(isinstance(v, str) for v in saved):
                track.saved = saved
            tracks.append(track)
    if not tracks:
        raise UsdImportError(f"{label}: nothing animated: no SkelRoot with an animation and "
                             f"no transform whose position has time samples, so there is "
                             f"no crowd to import")
    return tracks, notes


def _is_mover(prim) -> bool:
    """A prim that may carry a character: an Xform or a piece of geometry."""
    from pxr import UsdGeom, UsdSkel

    shaped = prim.IsA(UsdGeom.Xform) or prim.IsA(UsdGeom.Gprim)
    return shaped and not prim.IsA(UsdSkel.Skeleton)


def _xform_codes(prim) -> set[float]:
    """Time codes of the transforms of ``prim`` and of every prim above it."""
    from pxr import UsdGeom

    codes: set[float] = set()
    while prim and not prim.IsPseudoRoot():
        xformable = UsdGeom.Xformable(prim)
        if xformable:
            codes.update(xformable.GetTimeSamples())
        prim = prim.GetParent()
    return codes


def _take(budget: list[int], count: int, label: str) -> None:
    """Spend ``count`` samples of the stage's budget (checked before values are read)."""
    budget[0] -= count
    if budget[0] < 0:
        raise UsdImportError(f"{label}: more than {MAX_SAMPLES:,} time samples of moving "
                             f"characters; at most {MAX_SAMPLES:,} are read")


def _read_mover(prim, frame: _Frame, cache, budget: list[int], label: str) -> _Track | None:
    """A moving transform's world positions, or None when it does not move."""
    from pxr import Usd, UsdGeom

    own = UsdGeom.Xformable(prim)
    translated = any(op.GetOpType() == UsdGeom.XformOp.TypeTranslate and op.GetNumTimeSamples()
                     for op in own.GetOrderedXformOps())
    codes = sorted(_xform_codes(prim))
    if not codes:
        return None
    _take(budget, len(codes), label)
    world = np.empty((len(codes), 3))
    for k, code in enumerate(codes):
        cache.SetTime(Usd.TimeCode(code))
        world[k] = cache.GetLocalToWorldTransform(prim).ExtractTranslation()
    _check_positions(world, codes, prim, frame, label)
    if not translated and not np.ptp(world, axis=0).any():
        return None   # only turns or scales (a spinning prop): not a character
    points = _ground(world @ frame.to_bvh()) * frame.meters
    return _Track(str(prim.GetPath()), prim.GetName(), points, _seconds(codes, frame, prim, label))


def _read_skel_root(root, frame: _Frame, cache, budget: list[int], label: str,
                    notes: list[str]) -> _Track | None:
    """A SkelRoot's root-joint ground track and skeleton animation, or None (noted)."""
    from pxr import Usd, UsdSkel

    skel_cache = UsdSkel.Cache()
    skel_cache.Populate(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
    bound = UsdSkel.BindingAPI(root).GetSkeletonRel().GetTargets()
    skeletons = [UsdSkel.Skeleton(root.GetStage().GetPrimAtPath(t)) for t in bound]
    skeletons = [s for s in skeletons if s] or _skeletons_below(root)
    where = str(root.GetPath())
    if not skeletons:
        notes.append(f"skipped SkelRoot {where}: it holds no skeleton")
        return None
    if len(skeletons) > 1:
        notes.append(f"SkelRoot {where} holds {len(skeletons)} skeletons: the first is read")
    query = skel_cache.GetSkelQuery(skeletons[0])
    anim = query.GetAnimQuery() if query else None
    codes = sorted(set(anim.GetJointTransformTimeSamples() if anim else [])
                   | _xform_codes(skeletons[0].GetPrim()))
    if not query or not codes:
        notes.append(f"skipped SkelRoot {where}: its skeleton is not animated")
        return None
    parents = np.array(query.GetTopology().GetParentIndices(), dtype=np.int64)
    _take(budget, len(codes), label)
    if len(parents) == 0:
        notes.append(f"skipped SkelRoot {where}: its skeleton has no joints")
        return None
    if len(parents) > MAX_JOINTS:
        raise UsdImportError(f"{label}: {where}: skeleton of {len(parents)} joints, more than "
                             f"the {MAX_JOINTS} allowed")
    local = np.empty((len(codes), len(parents), 4, 4))
    placement = np.empty((len(codes), 4, 4))
    for k, code in enumerate(codes):
        time = Usd.TimeCode(code)
        local[k] = np.array(query.ComputeJointLocalTransforms(time))
        cache.SetTime(time)
        placement[k] = np.array(cache.GetLocalToWorldTransform(skeletons[0].GetPrim()))
    rest = np.array(query.ComputeJointLocalTransforms(Usd.TimeCode.Default(), True))
    bad = ~(np.isfinite(local).all(axis=(1, 2, 3)) & np.isfinite(placement).all(axis=(1, 2)))
    if bad.any() or not np.isfinite(rest).all():
        at = f"at time code {codes[int(np.flatnonzero(bad)[0])]:g}" if bad.any() else "at rest"
        raise UsdImportError(f"{label}: {where} has a joint transform that is not finite ({at})")
    world_root = _chain(local[:, 0], placement)
    _check_positions(world_root[:, 3, :3], codes, root, frame, label)
    skeleton, problem = _skeleton(query, parents, local, world_root, rest, frame)
    if problem:
        notes.append(f"SkelRoot {where}: {problem}; its path is kept without a clip")
    root_bvh = world_root[:, 3, :3] @ frame.to_bvh() * frame.meters
    return _Track(where, root.GetName(), _ground(root_bvh),
                  _exported_times(_seconds(codes, frame, root, label), codes, frame.rate), skeleton)


def _skeletons_below(root) -> list:
    from pxr import Usd, UsdSkel

    return [UsdSkel.Skeleton(p) for p in Usd.PrimRange(root) if p.IsA(UsdSkel.Skeleton)]


def _chain(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-vector products ``a @ b`` of ``(T, 4, 4)`` transforms (``a`` applied first)."""
    return np.einsum("tij,tjk->tik", a, b)


def _ground(bvh_positions: np.ndarray) -> np.ndarray:
    """Scene ground points ``(T, 2)`` of BVH-frame positions ``(T, 3)``: ``(X, -Z)``."""
    return np.stack([bvh_positions[:, 0], -bvh_positions[:, 2]], axis=1)


def _check_positions(world: np.ndarray, codes: list[float], prim, frame: _Frame,
                     label: str) -> None:
    """Positions ``(T, 3)`` finite and, in metres, within the scene's coordinate limit."""
    bad = ~(np.abs(world * frame.meters) <= COORDINATE_LIMIT).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        what = "is not finite" if not np.isfinite(world[k]).all() else \
            f"is outside +-{COORDINATE_LIMIT:g} m"
        raise UsdImportError(f"{label}: {prim.GetPath()}: position {world[k].tolist()} at time "
                             f"code {codes[k]:g} {what}")


def _seconds(codes: list[float], frame: _Frame, prim, label: str) -> np.ndarray:
    """``(T,)`` seconds of time codes, checked against the scene's time limit."""
    times = np.asarray(codes, dtype=np.float64) / frame.rate
    bad = ~(np.abs(times) <= TIME_LIMIT)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise UsdImportError(f"{label}: {prim.GetPath()}: time code {codes[k]!r} is "
                             f"{times[k]:g} s, outside +-{TIME_LIMIT:g} s")
    return times


def _exported_times(times: np.ndarray, codes: list[float], rate: float) -> np.ndarray:
    """``times (T,)``, or the times an export sampled them at if those give ``codes``.

    A time code can stand for two neighbouring doubles.  The exporter samples a skeleton
    at ``first + k / fps``; where that reproduces every code, those are the times it had.
    """
    if len(times) < 2:
        return times
    uniform = times[0] + (1.0 / _frame_rate(times, rate)) * np.arange(len(times))
    return uniform if np.array_equal(uniform * rate, np.asarray(codes)) else times


# -- skeletons --------------------------------------------------------------------------
def _skeleton(query, parents: np.ndarray, local: np.ndarray, world_root: np.ndarray,
              rest: np.ndarray, frame: _Frame) -> tuple[Skeleton | None, str | None]:
    """The animation as a :class:`Skeleton`, or None and why not.

    Parameters
    ----------
    local : (T, J, 4, 4) float64
        Joint-local transforms (row vectors), stage units.
    world_root : (T, 4, 4) float64
        The root joint's world transform.
    rest : (J, 4, 4) float64
        Rest transforms.
    """
    if (parents < 0).sum() != 1 or parents[0] >= 0:
        return None, "its skeleton has several root joints (a BVH clip has one)"
    order = _depth_first(parents)
    basis = np.eye(4)
    basis[:3, :3] = frame.to_bvh()
    root = _chain(world_root, np.broadcast_to(basis, world_root.shape))
    # A uniform scale above the root (a centimetre rig under a 0.01 transform) scales
    # every bone; the root's own rotation is what is left.
    scale = np.cbrt(np.linalg.det(root[:, :3, :3]))
    if not (scale > 0).all():
        return None, "its root transform is mirrored or degenerate"
    units = frame.meters * scale[:, None, None]
    translations = local[:, :, 3, :3] * units
    translations[:, 0] = root[:, 3, :3] * frame.meters
    linear = local[:, :, :3, :3].copy()
    linear[:, 0] = root[:, :3, :3] / scale[:, None, None]
    rotations = _quaternions(linear)
    tokens = [str(t) for t in query.GetJointOrder()]
    names = _joint_names(tokens)
    inverse = np.argsort(order)
    return Skeleton(names=[names[j] for j in order],
                     parents=np.array([inverse[p] if p >= 0 else -1 for p in parents[order]]),
                     rest=rest[order, 3, :3] * frame.meters * float(np.median(scale)),
                     rotations=rotations[:, order], translations=translations[:, order]), None


def _depth_first(parents: np.ndarray) -> np.ndarray:
    """Joint indices ``(J,)`` in depth-first order from the root (BVH's file order),
    children in their stage order."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents.tolist()):
        children.setdefault(p, []).append(j)
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children.get(j, [])))
    return np.array(order, dtype=np.int64)


def _joint_names(tokens: list[str]) -> list[str]:
    """BVH joint names: each token's last element, made unique."""
    names = [t.rsplit("/", 1)[-1] or "joint" for t in tokens]
    seen: dict[str, int] = {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
    return [n if seen[n] == 1 else f"{n}_{j}" for j, n in enumerate(names)]


def _quaternions(linear: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` ``(x, y, z, w)`` of row-vector rotation blocks
    ``(..., 3, 3)`` (USD multiplies row vectors: a block is the transpose of the
    column-vector matrix).  Columns are normalised first (scale, float32 drift).
    """
    m = np.swapaxes(linear, -1, -2)
    norms = np.linalg.norm(m, axis=-2, keepdims=True)
    m = m / np.where(norms > 0, norms, 1.0)
    # Shepperd's method: divide by the largest of the four candidates, so it is exact
    # to rounding for any rotation.
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    candidates = np.stack([m[..., 0, 0], m[..., 1, 1], m[..., 2, 2], trace], axis=-1)
    best = np.argmax(candidates, axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    for k in range(4):
        pick = best == k
        mk = m[pick]
        if k == 3:
            w = np.sqrt(1.0 + trace[pick]) / 2.0
            q[pick] = np.stack([(mk[:, 2, 1] - mk[:, 1, 2]) / (4 * w),
                                (mk[:, 0, 2] - mk[:, 2, 0]) / (4 * w),
                                (mk[:, 1, 0] - mk[:, 0, 1]) / (4 * w), w], axis=-1)
            continue
        a, b, c = k, (k + 1) % 3, (k + 2) % 3
        v = np.sqrt(1.0 + 2.0 * mk[:, a, a] - trace[pick]) / 2.0
        out = np.empty((len(mk), 4))
        out[:, a] = v
        out[:, b] = (mk[:, b, a] + mk[:, a, b]) / (4 * v)
        out[:, c] = (mk[:, c, a] + mk[:, a, c]) / (4 * v)
        out[:, 3] = (mk[:, c, b] - mk[:, b, c]) / (4 * v)
        q[pick] = out
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# -- the scene ----------------------------------------------------------------------------
def _make_scene(tracks: list[_Track], frame: _Frame, source: str) -> tuple[Scene, list[str]]:
    """The scene of ``tracks``, each skeleton with its rebuilt clip, and notes."""
    names, ids, notes = _saved_names_and_ids(tracks) or _names_and_ids([t.name for t in tracks])
    n = len(tracks)
    sizes = [len(t.times) for t in tracks]
    fps = np.array([_frame_rate(t.times, frame.rate) for t in tracks])
    scene = Scene(names=names, ids=ids, fps=fps,
                  offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                  points=np.concatenate([t.points for t in tracks]),
                  times=np.concatenate([t.times for t in tracks]))
    notes += _attach_baked(scene, tracks, source)
    movers = sum(t.skeleton is None for t in tracks)
    notes.append(f"{n - movers} SkelRoots and {movers} moving transforms became characters "
                 f"(upAxis {frame.up}, {frame.meters:g} m per unit, {frame.rate:g} time codes "
                 f"per second)")
    scene.metadata = {"up_axis": frame.up, "meters_per_unit": frame.meters,
                      "time_codes_per_second": frame.rate}
    return scene, notes


def _attach_baked(scene: Scene, tracks: list[_Track], source: str) -> list[str]:
    """Give each skeleton character its rebuilt clip, within :data:`MAX_CLIP_VALUES`."""
    wanted = {c: clip_size(t.points, t.times) for c, t in enumerate(tracks)
              if t.skeleton is not None}
    notes = [f"{tracks[c].prim}: its root does not move along the ground, so no clip "
             f"(a clip is played by distance walked)" for c, s in wanted.items() if s is None]
    sizes = {c: s for c, s in wanted.items() if s is not None}
    if not sizes:
        return notes
    # Three rotation channels per joint, three position channels per moving joint.
    width = {c: 3 * (len(tracks[c].skeleton.names) + int(moving_joints(tracks[c].skeleton).sum()))
             for c in sizes}
    total = sum((s[1] + 1) * width[c] for c, s in sizes.items())
    if total > MAX_CLIP_VALUES:
        scale = total / MAX_CLIP_VALUES
        if scale > MAX_OVERSAMPLE:
            raise UsdImportError(f"{source}: the skeleton animations would need {total:,} clip "
                                 f"values, more than {MAX_CLIP_VALUES * MAX_OVERSAMPLE:,}")
        sizes = {c: clip_size(tracks[c].points, tracks[c].times, scale) for c in sizes}
        notes.append(f"skeleton clips on a {scale:.2f} times coarser grid to stay within "
                     f"{MAX_CLIP_VALUES:,} values")
    approximate = 0
    for c, (step, count) in sizes.items():
        t = tracks[c]
        clip, missed = baked_clip(t.skeleton, t.points, t.times, t.name, step, count,
                                  f"{source}:{t.prim}")
        approximate += missed
        if not (np.abs(clip.arrays["motion"]) <= CLIP_VALUE_LIMIT).all():
            notes.append(f"{tracks[c].prim}: its clip would hold a value beyond "
                         f"+-{CLIP_VALUE_LIMIT:g} (it walks that far), so no clip")
            continue
        scene.clips.append(clip)
        scene.clip_index[c] = len(scene.clips) - 1
        scene.clip_phase[c] = 0.0
    if scene.clips:
        notes.append(f"{len(scene.clips)} skeleton animations attached as clips rebuilt from "
                     f"the stage (played by distance walked, no foot contacts): re-exported "
                     f"at the same times they give the stage's joints back")
    if approximate:
        notes.append(f"{approximate} skeleton samples come back approximately: their "
                     f"characters barely move there (key frames of their clips are shared)")
    return notes


def _frame_rate(times: np.ndarray, rate: float) -> float:
    """Samples per second of ``times (T,)``, 9 significant digits; ``rate`` for one."""
    if len(times) < 2:
        return rate
    fps = (len(times) - 1) / float(times[-1] - times[0])
    return float(f"{fps:.9g}")


def _saved_names_and_ids(tracks: list[_Track]) -> tuple[list[str], np.ndarray, list[str]] | None:
    """The names and ids an export kept, when every character has them and the ids are
    distinct whole numbers within int64; else None."""
    if not all(t.saved is not None for t in tracks):
        return None
    names = [t.saved[0] for t in tracks]
    texts = [t.saved[1] for t in tracks]
    if not all(re.fullmatch(r"-?\d{1,18}", text) for text in texts):
        return None
    ids = np.array([int(text) for text in texts], dtype=np.int64)
    if len(np.unique(ids)) != len(ids):
        return None
    return names, ids, [f"names and ids as the export kept them ({USD_NAME_KEY}, "
                        f"{USD_ID_KEY} in each prim's customData)"]


def _names_and_ids(prim_names: list[str]) -> tuple[list[str], np.ndarray, list[str]]:
    """Character names and ids from prim names (module docstring), and notes."""
    names = [n[2:] if re.fullmatch(r"c_\d.*", n) else n for n in prim_names]
    ids: list[int | None] = [None] * len(names)
    # Whole-number names ("12", as imported data is named) claim their id first, then
    # names ending in a number ("ped_0012", or "name_<id>" after a clash).
    for pattern in (r"(\d{1,15})", r".*?(\d{1,15})"):
        found = {k: int(m.group(1)) for k, n in enumerate(names)
                 if ids[k] is None and (m := re.fullmatch(pattern, n))}
        taken = {i for i in ids if i is not None}
        counts: dict[int, int] = {}
        for value in found.values():
            counts[value] = counts.get(value, 0) + 1
        for k, value in found.items():
            if counts[value] == 1 and value not in taken:
                ids[k] = value
    fresh = max((i for i in ids if i is not None), default=-1) + 1
    guessed = 0
    for k in range(len(ids)):
        if ids[k] is None:
            ids[k], fresh, guessed = fresh, fresh + 1, guessed + 1
    notes = ["names are the prim names (an export turned every character other than letters, "
             "digits and '_' into '_'); ids are the integers the names end with"]
    if guessed:
        notes.append(f"{guessed} characters got fresh ids (their names end in no integer of "
                     f"their own)")
    return names, np.array(ids, dtype=np.int64), notes
