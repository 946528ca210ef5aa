"""omase sweep: spec validation, the three executors (serial, process pool, a real dask LocalCluster) give
the same table, and the nominal condition matches the exact frequency-domain flutter point."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from omase.cli import main
from omase.sweep import load_spec, run_sweep
from omase_test_support import CASES, ROOT

SPEC = """format: omase-sweep/1
cases: [{case}]
q_design: [30000.0, 50000.0]
gains:
  nominal: null
  open loop: {{scale: 0.0}}
executor: {{kind: {kind}, workers: 2}}
output: {out}
plot: sweep.png
"""


def _spec(tmp_path, kind="serial", out="sweep.csv", **over):
    text = SPEC.format(case=CASES / "ase.yaml", kind=kind, out=out)
    for k, v in over.items():
        text = text.replace(f"{k}:", f"{k}: {v}\n_old_{k}:", 1) if v is not None else text
    p = tmp_path / "spec.yaml"
    p.write_text(text)
    return p


def test_executors_agree_and_nominal_matches_the_exact_flutter_point(tmp_path):
    rows = {}
    for kind in ("serial", "process", "dask"):
        if kind == "dask":
            pytest.importorskip("dask.distributed")
        spec = load_spec(_spec(tmp_path, kind))
        rows[kind] = run_sweep(spec)
    for kind in ("process", "dask"):
        for a, b in zip(rows["serial"], rows[kind]):
            assert {k: a[k] for k in a if k != "seconds"} == {k: b[k] for k in b if k != "seconds"}
    nominal = [r for r in rows["serial"] if r["gains"] == "nominal"]
    assert len(rows["serial"]) == 4 and not any(r["error"] for r in rows["serial"])
    # The ASE section's closed-loop flutter point, exact frequency domain: 62684 Pa (BENCHMARKS / test_flutter).
    for r in nominal:
        assert r["q_f"] == pytest.approx(62684.0, rel=3e-3)
        assert r["FM"] == pytest.approx((r["q_f"] - r["q_design"]) / r["q_design"], rel=1e-12)
    table = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(table) == 4 and float(table[0]["q_f"]) == pytest.approx(rows["serial"][0]["q_f"], rel=1e-12)
    assert (tmp_path / "sweep.png").stat().st_size > 5000


def test_parquet_output(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    run_sweep(load_spec(_spec(tmp_path, out="sweep.parquet")))
    t = pq.read_table(tmp_path / "sweep.parquet")
    assert t.num_rows == 4 and "q_f" in t.column_names


@pytest.mark.parametrize(
    "edit, field",
    [
        (("format: omase-sweep/1", "format: omase-sweep/9"), "format"),
        (("q_design: [30000.0, 50000.0]", "q_design: [-1.0]"), "q_design[0]"),
        (("kind: serial", "kind: mpi"), "executor.kind"),
        (("{scale: 0.0}", "{scale: x}"), "gains.open loop.scale"),
        (("output: sweep.csv", "output: sweep.xlsx"), "output"),
    ],
)
def test_bad_spec_is_one_line_naming_file_and_field(tmp_path, capsys, edit, field):
    p = _spec(tmp_path)
    p.write_text(p.read_text().replace(*edit))
    assert main(["sweep", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p) in err[0] and field in err[0], err


def test_cli_json(tmp_path):
    p = _spec(tmp_path)
    r = subprocess.run(
        [sys.executable, "-m", "omase.cli", "sweep", str(p), "--json"], capture_output=True, text=True, cwd=ROOT
    )
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)["rows"]
    assert len(rows) == 4 and "conditions" in r.stderr
