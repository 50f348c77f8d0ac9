"""Errors as data (issue 22): below core/app/ (and in the Pipeline) no raised message names a
command-line flag; the error carries its setting, value and limit; the CLI words the setting
as its flag, the job protocol returns the data, the Python API reads the neutral name."""

import argparse
import ast
import json
import re
from pathlib import Path

import pytest

from flatbundle.core.app import job
from flatbundle.core.app.cli import FLAGS, build_parser, main
from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.errors import FIELDS, InputError
from flatbundle.core.mesh.files import save_mesh
from flatbundle.core.mesh.structured import torus3_mesh

CORE = Path(__file__).resolve().parents[1] / "core"


def cli_flags() -> set[str]:
    """Every ``--option`` of the CLI and its subcommands (but --help)."""
    flags: set[str] = set()

    def walk(parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            flags.update(s for s in action.option_strings if s.startswith("--"))
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    walk(sub)

    walk(build_parser())
    return flags - {"--help"}


def raised_texts(path: Path):
    """(line, text) of every string literal inside a ``raise`` statement of ``path``."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    yield sub.lineno, sub.value


def test_no_message_below_the_application_layer_names_a_flag():
    flags = cli_flags()
    assert {"--k", "--eigen", "--flip", "--domain", "--solver"} <= flags
    files = [p for p in CORE.rglob("*.py")
             if "app" not in p.relative_to(CORE).parts[:1] or p.name == "pipeline.py"]
    found = [f"{p.relative_to(CORE)}:{line}: {flag}" for p in files
             for line, text in raised_texts(p)
             for flag in re.findall(r"--[a-z][a-z-]*", text) if flag in flags]
    assert found == []


def test_every_field_is_a_flag_of_the_cli():
    assert {FLAGS[f] for f in FIELDS} <= cli_flags()


@pytest.fixture(scope="module")
def torus(tmp_path_factory):
    return save_mesh(torus3_mesh(3), tmp_path_factory.mktemp("errors") / "t3.npz")


def test_python_reads_the_setting_the_cli_its_flag_the_job_its_data(torus, capsys, tmp_path):
    pipe = Pipeline(torus3_mesh(3))
    with pytest.raises(InputError) as caught:
        pipe.character_spectrum([0.5], [], 1, 4)
    exc = caught.value
    assert (exc.field, exc.value, exc.limit) == ("phases", [0.5], 3)
    assert str(exc).startswith("phases needs 3 entries") and "--" not in str(exc)

    assert main(["spectrum", str(torus), "--phases", "0.5", "--k", "4"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flatbundle: error: --phases needs 3 entries"), err

    spec = {"source": {"kind": "mesh", "path": str(torus)}, "action": "compute",
            "phases": [0.5], "k": 4}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    assert job.main([str(tmp_path / "spec.json"), str(tmp_path / "out")]) == 2
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["error"].startswith("Phases needs 3 entries") and "--" not in line["error"]
    assert (line["field"], line["value"], line["limit"]) == ("phases", [0.5], 3)
    assert line["template"].startswith("$phases needs")


def test_a_wrapped_naming_error_keeps_its_data(torus, capsys):
    pipe = Pipeline(torus3_mesh(3))
    with pytest.raises(InputError) as caught:
        pipe.resolve(holonomy=[1], flip=["x"])
    assert caught.value.field == "flip" and "--" not in str(caught.value)
    assert main(["spectrum", str(torus), "--flip", "w", "--k", "4"]) == 2
    err = capsys.readouterr().err
    assert "in --flip; the loops are" in err, err


@pytest.mark.parametrize(("spec", "field"), [
    ({"source": {"kind": "preset", "name": "torus3"}, "k": 0}, "k"),
    ({"source": {"kind": "preset", "name": "torus3"}, "holonomy": [2]}, "holonomy"),
    ({"source": {"kind": "curves", "path": "c.npz", "tube_radius": "0.1"}},
     "source.tube_radius"),
])
def test_a_bad_spec_field_is_named_as_data(capsys, tmp_path, spec, field):
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    assert job.main([str(tmp_path / "spec.json"), str(tmp_path / "out")]) == 2
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["field"] == field and "value" in line


def test_the_panel_words_a_job_error_line_by_its_controls():
    """The child's JSON error line carries the template; the add-on (no bpy needed) names each
    setting by the panel's control, and a line without data keeps its sentence."""
    from flatbundle.core.app.job import error_message
    from flatbundle.core.errors import InputError
    from flatbundle.flatbundle_addon.texts import job_error_text

    msg = error_message(InputError("raise $k above $eigen or choose another class ($flip / "
                                   "$holonomy)", field="k", value=3, limit=4))
    assert msg["field"] == "k" and "--" not in msg["error"]
    assert job_error_text(msg) == ('Raise "Eigenfunctions" above "Surface from eigenfunction" '
                                   'or choose another class ("Flip").')
    assert job_error_text({"error": "The mesh is empty."}) == "The mesh is empty."
