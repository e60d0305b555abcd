"""Test set-up shared by every test module.

Qt aborts the process when there is no display and no platform plugin is chosen, so
the offscreen platform is set here, before anything can import Qt.
"""

import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

# CI (CI=true) draws the same hypothesis examples every run, so a landing is never
# decided by a new random draw; local runs keep exploring new examples.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

REPO = Path(__file__).resolve().parents[1]
# The real pedestrian and motion-capture data live beside the repository (CI has a copy).
SHARED_DATA = REPO.parent / "shared" / "data"
TRAJECTORIES = SHARED_DATA / "trajectories"
BVH = SHARED_DATA / "bvh"
SAMPLE_SCENES = REPO / "sample_scenes"


@pytest.fixture(scope="session")
def trajectories() -> Path:
    """Folder of the real pedestrian datasets; the suite needs it, so it fails loudly."""
    assert TRAJECTORIES.is_dir(), f"real data not found at {TRAJECTORIES}"
    return TRAJECTORIES


@pytest.fixture(scope="module")
def zara():
    """The real UCY zara01 crowd with its groups, imported once per test module."""
    from crowdcage_app.scene.importers import import_trajectories
    return import_trajectories(TRAJECTORIES / "ucy_zara01" / "obsmat.txt", format="obsmat").scene


@pytest.fixture(scope="module")
def hopping():
    """The chicken-hopping sample, loaded once per test module."""
    from crowdcage_app.scene.fileformat import load_scene
    return load_scene(SAMPLE_SCENES / "hopping.crowd")


@pytest.fixture(autouse=True)
def _collect_like_the_editor():
    """Once an editor window has switched the automatic collector off (see
    ``ui/ui_gc.py``), collect between tests as its UI-thread timer would."""
    yield
    ui_gc = sys.modules.get("crowdcage_app.ui.ui_gc")
    if ui_gc is not None and ui_gc._collector is not None:
        ui_gc._collector.check()
