"""Characters leave and join the scene: ``delete_characters`` removes every character
with a point in a cage; ``insert`` brings in a ``.crowd`` scene or an importable
trajectory file (characters, interactions, clips, obstacles) placed, with fresh ids and a
new cage around it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...scene.compose import without_characters
from ..commands import ReplaceCharacters
from ..registry import Field, MenuEntry, OpSpec, register
from .cages import CAGE
from .clone import NEW_CAGE, ROTATION, TIME_OFFSET, TRANSLATE, prepare_adding


def prepare_delete_characters(session, cage_id):
    """The scene without the cage's characters (whole), their interactions and the
    cages left empty; the others keep their points exactly."""
    from ..session import Prepared

    scene, cage = session.scene, session.cage(cage_id)
    characters = np.unique(np.searchsorted(scene.offsets, cage.point_indices, side="right") - 1)
    after, _ = without_characters(scene, characters)
    return Prepared(ReplaceCharacters("delete characters", scene, after),
                    {"deleted": int(len(characters))}, scene.revision)


def read_crowd(path: str):
    """The scene in ``path``: a ``.crowd`` file, or any trajectory file the importers read."""
    from ...scene.fileformat import load_scene
    from ...scene.importers import import_trajectories

    return load_scene(path) if Path(path).suffix == ".crowd" else import_trajectories(path).scene


def prepare_insert(session, path, **placement):
    """``path``'s crowd placed into the scene (turned about its own centroid)."""
    group = read_crowd(path)
    about = group.points.mean(axis=0) if group.n_points else np.zeros(2)
    return prepare_adding(session, group, about, "insert", **placement)


register(OpSpec(
    "delete_characters", (CAGE,),
    "removes every character with a point in the cage, with its interactions",
    prepare=prepare_delete_characters, job=False,
    summary=lambda report: f"{report['deleted']} characters deleted",
    menus=(MenuEntry("delete_characters", "Delete C&haracters", "&Cage", ("Shift+Del",),
                     "Remove every character with a point in the selected cage",
                     selection="cage"),)))
register(OpSpec(
    "insert", (Field("file", "path", required=True, keyword="path",
                     doc=".crowd or a trajectory file"),
               TRANSLATE, ROTATION, TIME_OFFSET, NEW_CAGE),
    "brings in the crowd of a file (placed, fresh ids) with a new cage around it",
    prepare=prepare_insert, selects=lambda new: [new]))
