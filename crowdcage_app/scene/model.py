"""The crowd data model (section 3 of the paper, ``DESIGN.md`` "Data model").

All path points of all characters live in one ``(P, 2)`` array with CSR ``offsets``:
character ``c`` owns rows ``offsets[c]:offsets[c + 1]``.  Positions are metres on the
ground plane, ``times`` are reference seconds, strictly increasing per character.

Every record type is a dataclass whose array fields are listed with their dtype and
trailing shape in ``ARRAYS``; the scene file format and :func:`validate` walk those
lists, so a new field needs one line here and nothing in the file code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .events import Signal


class SceneError(ValueError):
    """A scene breaks the data model; the message names the field (and character)."""


def _empty(dtype: str, *trailing: int) -> np.ndarray:
    return np.zeros((0, *trailing), dtype=dtype)


@dataclass(eq=False)
class SpatialInteractions:
    """Spatial interactions of eq. (1): character ``a`` at frame ``i`` with ``b`` at ``j``.

    Attributes
    ----------
    a, i, b, j : (K,) int64
        Character indices (rows of the scene, not ids) and frame indices within them.
    c : (K, 2) float64
        ``(cx, cy)``: ``p_a_i - p_b_j`` in the tangent/normal frame of ``b`` at ``j``.
    d : (K, 2) float64
        ``(dx, dy)``: ``p_b_j - p_a_i`` in the tangent/normal frame of ``a`` at ``i``.
    """

    a: np.ndarray = field(default_factory=lambda: _empty("int64"))
    i: np.ndarray = field(default_factory=lambda: _empty("int64"))
    b: np.ndarray = field(default_factory=lambda: _empty("int64"))
    j: np.ndarray = field(default_factory=lambda: _empty("int64"))
    c: np.ndarray = field(default_factory=lambda: _empty("float64", 2))
    d: np.ndarray = field(default_factory=lambda: _empty("float64", 2))

    ARRAYS: ClassVar[dict[str, tuple[str, tuple[int, ...]]]] = {
        "a": ("int64", ()), "i": ("int64", ()), "b": ("int64", ()), "j": ("int64", ()),
        "c": ("float64", (2,)), "d": ("float64", (2,)),
    }

    def __len__(self) -> int:
        return len(self.a)


@dataclass(eq=False)
class TemporalInteractions:
    """Temporal interactions of eq. (2): ``t_a_i = t_b_j + g``.

    Attributes
    ----------
    a, i, b, j : (K,) int64
        Character indices and frame indices, as in :class:`SpatialInteractions`.
    g : (K,) float64
        Time offset in seconds; 0 means the two frames are synchronised.
    """

    a: np.ndarray = field(default_factory=lambda: _empty("int64"))
    i: np.ndarray = field(default_factory=lambda: _empty("int64"))
    b: np.ndarray = field(default_factory=lambda: _empty("int64"))
    j: np.ndarray = field(default_factory=lambda: _empty("int64"))
    g: np.ndarray = field(default_factory=lambda: _empty("float64"))

    ARRAYS: ClassVar[dict[str, tuple[str, tuple[int, ...]]]] = {
        "a": ("int64", ()), "i": ("int64", ()), "b": ("int64", ()), "j": ("int64", ()),
        "g": ("float64", ()),
    }

    def __len__(self) -> int:
        return len(self.a)


@dataclass(eq=False)
class Obstacles:
    """Obstacle polygons on the ground plane, CSR like the paths.

    Attributes
    ----------
    points : (Q, 2) float64
        Polygon vertices in metres, each polygon open (first vertex not repeated).
    offsets : (O + 1,) int64
        Polygon ``o`` is ``points[offsets[o]:offsets[o + 1]]``.
    """

    points: np.ndarray = field(default_factory=lambda: _empty("float64", 2))
    offsets: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype="int64"))

    ARRAYS: ClassVar[dict[str, tuple[str, tuple[int, ...]]]] = {
        "points": ("float64", (2,)), "offsets": ("int64", ()),
    }

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def polygon(self, o: int) -> np.ndarray:
        """Vertices of polygon ``o`` as a ``(q, 2)`` view."""
        return self.points[self.offsets[o]:self.offsets[o + 1]]

    @classmethod
    def from_polygons(cls, polygons: list[np.ndarray]) -> "Obstacles":
        sizes = [len(p) for p in polygons]
        return cls(
            points=np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polygons])
            if polygons else _empty("float64", 2),
            offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        )


@dataclass(eq=False)
class Clip:
    """Full-body motion shared by characters (filled in by the full-body issue).

    Attributes
    ----------
    name : str
        Display name, usually the source file's stem.
    meta : dict
        JSON data: skeleton hierarchy, channel layout, frame time, units.
    arrays : dict of str to ndarray
        Numeric data, for example ``offsets (J, 3)`` and ``motion (F, C)``.
    """

    name: str
    meta: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(eq=False)
class Cage:
    """A spatial or temporal cage (section 4; built by ``geometry``).

    For ``space == "temporal"`` coordinates are ``(reference time, track row)``.

    Attributes
    ----------
    id : str
        Unique within the scene.
    space : {"spatial", "temporal"}
    boundary : (m, 2) float64
        Boundary polygon, counter-clockwise, open.
    vertices : (n, 2) float64
        Mesh vertices, the ``m`` boundary vertices first.
    triangles : (t, 3) int64
        Mesh triangles indexing ``vertices``.
    point_indices : (k,) int64
        Enclosed path points (rows of ``Scene.points``), ascending.
    mvc : (k, m) float64
        Mean value coordinates of the enclosed points w.r.t. ``boundary``.
    padding : (k,) float64
        Blend weight in [0, 1] between deformed (1) and original (0) position.
    rows : (N,) float64
        For temporal cages the track row of each character when the cage was made,
        empty for spatial cages.
    deformed : (n, 2) float64
        Current positions of the mesh vertices after the edits so far; empty while
        the cage is undeformed.  ``vertices`` stays the rest shape that ARAP and the
        snapback ranges refer to.
    params : dict
        JSON: the parameters the cage was built with (margin, max_vertices, ...).
    rest : (k, 2) float64
        Where the enclosed points were when the cage was made (in the cage's space,
        unscaled): the input of ``mvc``.  A scene file keeps these instead of the
        coordinates, which follow from them and the boundary (16 bytes a point
        instead of 8 m); empty for cages read from format-1 files, which keep ``mvc``.
    padding_depths : (r,) float64
        The padding depth of each run of enclosed frames (consecutive frames of one
        character), so that a file can leave ``padding`` out too; empty for cages of
        format-1 files.
    """

    id: str
    space: str
    boundary: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray
    point_indices: np.ndarray
    mvc: np.ndarray
    padding: np.ndarray
    rows: np.ndarray = field(default_factory=lambda: _empty("float64"))
    deformed: np.ndarray = field(default_factory=lambda: _empty("float64", 2))
    params: dict[str, Any] = field(default_factory=dict)
    rest: np.ndarray = field(default_factory=lambda: _empty("float64", 2))
    padding_depths: np.ndarray = field(default_factory=lambda: _empty("float64"))

    ARRAYS: ClassVar[dict[str, tuple[str, tuple[int, ...]]]] = {
        "boundary": ("float64", (2,)), "vertices": ("float64", (2,)),
        "triangles": ("int64", (3,)), "point_indices": ("int64", ()),
        "mvc": ("float64", (-1,)), "padding": ("float64", ()), "rows": ("float64", ()),
        "deformed": ("float64", (2,)), "rest": ("float64", (2,)),
        "padding_depths": ("float64", ()),
    }
    SPACES: ClassVar[tuple[str, ...]] = ("spatial", "temporal")
    #: What a spatial cage's drags do with interactions at its boundary (``params``);
    #: the first is the default (see :mod:`crowdcage_app.edit.spatial_edit`).
    BOUNDARY_INTERACTIONS: ClassVar[tuple[str, ...]] = ("keep", "relax", "carry")

    @property
    def boundary_interactions(self) -> str:
        """The spatial cage's setting in ``params`` (files from before it: the default)."""
        return self.params.get("boundary_interactions", self.BOUNDARY_INTERACTIONS[0])

    @property
    def current_vertices(self) -> np.ndarray:
        """Mesh vertices as edited so far, ``(n, 2)``."""
        return self.deformed if len(self.deformed) else self.vertices

    @property
    def current_boundary(self) -> np.ndarray:
        """Boundary as edited so far, ``(m, 2)``."""
        return self.current_vertices[:len(self.boundary)]


@dataclass(eq=False)
class Scene:
    """A crowd animation with its interactions, obstacles, clips and cages.

    Attributes
    ----------
    names : list of str, length N
        Display names of the characters.
    ids : (N,) int64
        Unique character ids (the source data's ids for imported scenes).
    fps : (N,) float64
        Nominal frame rate of each character's samples.
    offsets : (N + 1,) int64
        CSR offsets into ``points`` and ``times``.
    points : (P, 2) float64
        Path points in metres.
    times : (P,) float64
        Reference time of each point in seconds, strictly increasing per character.
    spatial, temporal : interactions of eq. (1) and (2).
    obstacles : :class:`Obstacles`
    clips : list of :class:`Clip`
    clip_index : (N,) int64
        Index into ``clips`` per character, -1 for none.
    clip_phase : (N,) float64
        Clip time in seconds at the character's first frame.
    cages : list of :class:`Cage`
    track_rows : (N,) int64
        Row of each character in the time-track view, a permutation of ``0..N-1``.
    metadata : dict
        JSON data: source, credits, import notes.

    ``revision`` counts changes announced with :meth:`notify`; it is not saved.
    """

    names: list[str]
    ids: np.ndarray
    fps: np.ndarray
    offsets: np.ndarray
    points: np.ndarray
    times: np.ndarray
    spatial: SpatialInteractions = field(default_factory=SpatialInteractions)
    temporal: TemporalInteractions = field(default_factory=TemporalInteractions)
    obstacles: Obstacles = field(default_factory=Obstacles)
    clips: list[Clip] = field(default_factory=list)
    clip_index: np.ndarray | None = None
    clip_phase: np.ndarray | None = None
    cages: list[Cage] = field(default_factory=list)
    track_rows: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    ARRAYS: ClassVar[dict[str, tuple[str, tuple[int, ...]]]] = {
        "ids": ("int64", ()), "fps": ("float64", ()), "offsets": ("int64", ()),
        "points": ("float64", (2,)), "times": ("float64", ()),
        "clip_index": ("int64", ()), "clip_phase": ("float64", ()), "track_rows": ("int64", ()),
    }

    def __post_init__(self) -> None:
        n = len(self.names)
        if self.clip_index is None:
            self.clip_index = np.full(n, -1, dtype=np.int64)
        if self.clip_phase is None:
            self.clip_phase = np.zeros(n, dtype=np.float64)
        if self.track_rows is None:
            self.track_rows = np.arange(n, dtype=np.int64)
        self.revision = 0
        self.changed = Signal()

    # -- sizes and slices ---------------------------------------------------------
    @property
    def n_characters(self) -> int:
        return len(self.names)

    @property
    def n_points(self) -> int:
        return len(self.points)

    def frames(self, c: int) -> slice:
        """Rows of character ``c`` in ``points`` and ``times``."""
        return slice(int(self.offsets[c]), int(self.offsets[c + 1]))

    def path(self, c: int) -> np.ndarray:
        """Path of character ``c`` as a ``(q, 2)`` view."""
        return self.points[self.frames(c)]

    def track(self, c: int) -> np.ndarray:
        """Time track of character ``c`` as a ``(q,)`` view."""
        return self.times[self.frames(c)]

    def point_character(self) -> np.ndarray:
        """Character index of every point, ``(P,)`` int64."""
        return np.repeat(np.arange(self.n_characters, dtype=np.int64), np.diff(self.offsets))

    def index_of_id(self, character_id: int) -> int:
        hits = np.flatnonzero(self.ids == character_id)
        if len(hits) == 0:
            raise SceneError(f"no character with id {character_id}")
        return int(hits[0])

    def describe(self, c: int) -> str:
        """``"character 3 (id 17, 'ped 17')"`` for messages."""
        return f"character {c} (id {int(self.ids[c])}, {self.names[c]!r})"

    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of all path points (zeros for an empty scene)."""
        if self.n_points == 0:
            return (0.0, 0.0, 0.0, 0.0)
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def duration(self) -> float:
        """Seconds from the earliest to the latest reference time."""
        return float(self.times.max() - self.times.min()) if self.n_points else 0.0

    # -- change notification --------------------------------------------------------
    def notify(self, what: str) -> None:
        """Announce a change of ``what`` (a field name): bump ``revision``, emit ``changed``."""
        self.revision += 1
        self.changed.emit(what)

    def copy(self) -> "Scene":
        """A deep copy with every array copied (events and revision are not copied)."""
        return copy_record(self)

    def snapshot(self) -> "Scene":
        """A copy to write out while editing goes on: every array copied but the cages',
        which are shared, as cages are values never changed once built (on Table 2
        row e a cage's coordinates are 740 MB, the rest of the scene 60 MB)."""
        copied = copy_record(dataclasses.replace(self, cages=[]))
        copied.cages = list(self.cages)
        return copied


def copy_record(record: Any) -> Any:
    """Deep copy of a model dataclass: arrays copied, lists and dicts copied recursively."""
    def dup(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            return value.copy()
        if dataclasses.is_dataclass(value):
            return copy_record(value)
        if isinstance(value, list):
            return [dup(v) for v in value]
        if isinstance(value, dict):
            return {k: dup(v) for k, v in value.items()}
        return value

    return type(record)(**{f.name: dup(getattr(record, f.name)) for f in dataclasses.fields(record)})


def records_equal(x: Any, y: Any) -> bool:
    """Exact equality of two model values: arrays compared by dtype, shape and bytes."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and x.dtype == y.dtype
                and x.shape == y.shape and x.tobytes() == y.tobytes())
    if dataclasses.is_dataclass(x):
        return type(x) is type(y) and all(
            records_equal(getattr(x, f.name), getattr(y, f.name)) for f in dataclasses.fields(x))
    if isinstance(x, list):
        return isinstance(y, list) and len(x) == len(y) and all(map(records_equal, x, y))
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(records_equal(x[k], y[k]) for k in x)
    return type(x) is type(y) and x == y
