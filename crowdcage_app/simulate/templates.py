"""The scenarios bundled with CrowdCage (``sample_scenes/scenarios``), to start from."""

from pathlib import Path

#: Folder of the bundled scenarios.
FOLDER = Path(__file__).resolve().parent.parent.parent / "sample_scenes" / "scenarios"
#: The bundled scenario files, by name.
BUNDLED = sorted(FOLDER.glob("*.json"))
#: The one the editor's form starts from.
DEFAULT = FOLDER / "corridor.json"
