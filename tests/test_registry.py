"""The op registry: one definition per operation feeds the script parser, the session,
the README's table and the menus."""

import re

import numpy as np
import pytest

from conftest import REPO, SAMPLE_SCENES
from crowdcage_app.edit import registry
from crowdcage_app.edit.registry import Field, OpSpec, operations
from crowdcage_app.edit.script import ScriptError, check_script, run_script
from crowdcage_app.edit.session import EditSession, Prepared
from crowdcage_app.edit.commands import ReplaceCages
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.model import records_equal

README_TABLE = re.compile(r"^\| `([a-z_]+)`(?: / `([a-z_]+)`)? \|", re.MULTILINE)


def readme_ops() -> set[str]:
    text = (REPO / "README.md").read_text()
    section = text[text.index("### Editing from a script"):text.index("### Drags on real crowds")]
    return {name for match in README_TABLE.finditer(section) for name in match.groups() if name}


def test_every_registered_op_is_in_the_readme_table_and_back():
    assert readme_ops() == set(operations())


def test_every_op_has_one_step_and_documents_its_fields():
    for spec in operations().values():
        assert (spec.prepare is None) != (spec.apply is None), spec.name
        assert spec.doc, spec.name
        assert len({f.name for f in spec.fields}) == len(spec.fields), spec.name
        for f in spec.fields:
            if f.kind == "choice":
                assert f.choices and (f.default is None or f.default in f.choices)
            if f.default is not None and f.kind in ("number", "integer") and f.range:
                assert f.range[0] <= f.default <= f.range[1], (spec.name, f.name)


def test_menu_entries_name_fields_their_op_has():
    for spec in operations().values():
        names = {f.name for f in spec.fields}
        for entry in spec.menus:
            assert set(entry.ask) <= names and set(entry.fixed) <= names, entry.name
            if entry.selection in ("cage", "each"):
                assert "cage" in names
            if entry.selection in ("two", "several"):
                assert "cages" in names
            if entry.selection == "from_to":
                assert {"from", "to"} <= names


@pytest.mark.parametrize("field, value, message", [
    (Field("s", "number", range=(0.01, 100.0)), float("nan"), r"s: must be a number in \[0.01, 100\]"),
    (Field("s", "number", range=(0.01, 100.0)), 0, r"s: must be a number in \[0.01, 100\], got 0"),
    (Field("s", "number"), True, r"s: must be a number, got True"),
    (Field("n", "integer", range=(3, 400)), 2.5, r"n: must be an integer in \[3, 400\]"),
    (Field("p", "point", range=(0, 1e6)), [1, float("inf")], r"p: coordinates must be finite"),
    (Field("p", "point", range=(0, 1e6)), [1e7, 0], r"p: coordinates must lie within \+-1e\+06"),
    (Field("p", "points"), [[0, 0], [1]], r"p: must be a list of (1 to 100,000 )?\[x, y\] points"),
    (Field("k", "choice", choices=("a", "b")), "c", r"k: must be one of a, b, got 'c'"),
    (Field("c", "cages"), "c1", r"c: must be a list of cage ids"),
])
def test_a_field_out_of_range_names_itself_and_its_range(field, value, message):
    with pytest.raises(registry.InputError, match=message) as info:
        field.parse(value)
    assert "\n" not in str(info.value)


def test_an_op_is_one_registration_away_from_scripts_and_the_session():
    """A new op is one OpSpec: the parser, session.run and run_script know it at once."""
    def prepare_rename(session, cage_id, new_id):
        cage = session.cage(cage_id)
        new_id = session.check_new_id(new_id)
        after = [type(cage)(**{**vars(c), "id": new_id}) if c.id == cage_id else c
                 for c in session.scene.cages]
        return Prepared(ReplaceCages("rename", session.scene.cages, after), new_id,
                        session.scene.revision)

    spec = OpSpec("rename_cage", (Field("cage", "cage", required=True, keyword="cage_id"),
                                  Field("to", "new_id", required=True, keyword="new_id")),
                  "renames a cage", prepare=prepare_rename)
    operations()
    registry.register(spec)
    try:
        session = EditSession(load_scene(SAMPLE_SCENES / "march.crowd"))
        session.lasso([[-1, -4], [20, -4], [20, 4], [-1, 4]], cage_id="c1")
        assert session.run("rename_cage", cage="c1", to="front") == "front"
        report = run_script(session, check_script({"ops": [
            {"op": "rename_cage", "cage": "front", "to": "lead", "note": "ignored"}]}))
        assert report[0]["result"] == "lead" and [c.id for c in session.scene.cages] == ["lead"]
        with pytest.raises(ScriptError, match=r"op 0 \(rename_cage\): missing field 'to'"):
            check_script({"ops": [{"op": "rename_cage", "cage": "lead"}]})
        session.undo()
        assert [c.id for c in session.scene.cages] == ["front"]
    finally:
        del registry.OPS["rename_cage"]


def test_a_refused_op_leaves_scene_and_history_as_they_were():
    session = EditSession(load_scene(SAMPLE_SCENES / "march.crowd"))
    session.lasso([[-1, -4], [20, -4], [20, 4], [-1, 4]], cage_id="c1")
    before, labels = session.scene.copy(), session.history.labels()
    for op in ({"op": "transform", "cage": "c1", "scale": 0},
               {"op": "transform", "cage": "c1", "rotate": float("nan")},
               {"op": "retime", "cage": "c1", "speed": -1},
               {"op": "transform", "cage": "nope"},
               {"op": "paste"},
               {"op": "delete_obstacle", "index": 0},
               {"op": "add_obstacle", "polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}):
        with pytest.raises(ScriptError) as info:
            run_script(session, [op])
        assert "\n" not in str(info.value)
        assert records_equal(session.scene, before) and session.history.labels() == labels


def test_set_cage_to_its_own_setting_is_no_undo_step():
    session = EditSession(load_scene(SAMPLE_SCENES / "march.crowd"))
    session.lasso([[-1, -4], [20, -4], [20, 4], [-1, 4]], cage_id="c1")
    session.run("set_cage", cage="c1", boundary_interactions="keep")
    assert session.history.labels() == ["lasso"]
    session.run("set_cage", cage="c1", boundary_interactions="relax")
    assert session.history.labels() == ["lasso", "set cage"]
    assert np.isfinite(session.scene.points).all()
