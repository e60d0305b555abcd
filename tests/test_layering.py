"""The headless layers never import Qt (DESIGN.md: only ui/ may)."""

import ast
import subprocess
import sys
from pathlib import Path

import crowdcage_app

PACKAGE = Path(crowdcage_app.__file__).parent
HEADLESS = ("scene", "geometry", "solve", "motion", "edit", "bench", "simulate", "analysis")
QT = ("PySide6", "pyqtgraph", "shiboken6")


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def test_no_module_outside_ui_imports_qt():
    offenders = [f"{path.relative_to(PACKAGE)} imports {name}"
                 for layer in HEADLESS for path in (PACKAGE / layer).rglob("*.py")
                 for name in _imports(path) if name.split(".")[0] in QT]
    assert offenders == []


def test_importing_every_headless_module_loads_no_qt():
    modules = sorted(
        ".".join(("crowdcage_app",) + path.relative_to(PACKAGE).with_suffix("").parts)
        for layer in HEADLESS for path in (PACKAGE / layer).rglob("*.py"))
    modules = [m.removesuffix(".__init__") for m in modules] + ["crowdcage_app.cli"]
    code = ("import importlib, sys\n"
            f"for m in {modules!r}: importlib.import_module(m)\n"
            f"print(sorted(k for k in sys.modules if k.split('.')[0] in {QT!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
