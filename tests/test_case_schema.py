"""The omase-case/1 JSON Schema: shipped in the package, published in docs/, the source of the reader's keys, and
in agreement with the reader on the bundled cases and on files it refuses."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from omase.case import KEYS, REQUIRED, SCHEMA, SCHEMA_FILE, load_case
from omase.errors import CaseError

ROOT = Path(__file__).resolve().parents[1]
CASE_FILES = sorted(p for p in (ROOT / "cases").rglob("*.yaml") if "sweeps" not in p.parts)  # sweeps: another format


def test_the_schema_is_a_valid_json_schema_and_the_published_copy_is_the_same():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    assert json.loads((ROOT / "docs" / "omase-case-1.schema.json").read_text()) == SCHEMA
    assert SCHEMA_FILE.is_file() and SCHEMA_FILE.parent.name == "schema"


@pytest.mark.parametrize("path", CASE_FILES, ids=lambda p: p.name)
def test_every_bundled_case_is_valid_against_the_schema(path):
    jsonschema.validate(yaml.safe_load(path.read_text()), SCHEMA)
    load_case(path)  # and the reader takes it


def test_the_reader_takes_its_keys_from_the_schema():
    assert KEYS[""] == tuple(SCHEMA["properties"])
    assert KEYS["control.sensors[]"] == tuple(
        SCHEMA["properties"]["control"]["properties"]["sensors"]["items"]["properties"]
    )
    assert REQUIRED[""] == tuple(SCHEMA["required"])


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda c: c["reference"].update(chord=1.0), "reference"),  # an unknown key
        (lambda c: c["reference"].pop("velocity"), "reference.velocity"),  # a required key missing
        (lambda c: c["control"]["sensors"][0].update(kind="position"), "control.sensors[0].kind"),  # not an option
    ],
)
def test_schema_and_reader_refuse_the_same_files(edit, field, tmp_path):
    src = ROOT / "cases" / "typical_section" / "ase.yaml"
    case = yaml.safe_load(src.read_text())
    edit(case)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(case, SCHEMA)
    for f in src.parent.glob("ase.*npz"):  # ase.npz and its stored fit
        (tmp_path / f.name).write_bytes(f.read_bytes())
    bad = tmp_path / "ase.yaml"
    bad.write_text(yaml.safe_dump(case))
    with pytest.raises(CaseError) as e:
        load_case(bad)
    assert e.value.field == field
