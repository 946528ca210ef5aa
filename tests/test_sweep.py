"""omase sweep: spec validation, the three executors (serial, process pool, a real dask LocalCluster) give
the same table, and the nominal condition matches the exact frequency-domain flutter point."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from omase.cli import main
from omase.stability.frequency_domain import exact_flutter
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


def test_executors_agree_and_nominal_matches_the_exact_flutter_point(tmp_path, ase_exact):
    rows = {}
    for kind in ("serial", "process", "dask"):
        spec = load_spec(_spec(tmp_path, kind))
        rows[kind] = run_sweep(spec)
    # The workers run one BLAS thread each and the serial run the default: the same answers, round-off apart (seen:
    # 3e-15 relative in one phase margin; numbers to 1e-12, everything else exactly).
    for kind in ("process", "dask"):
        for a, b in zip(rows["serial"], rows[kind]):
            assert a.keys() == b.keys()
            for k in a.keys() - {"seconds"}:
                num = isinstance(a[k], float) and isinstance(b[k], float)
                assert b[k] == (pytest.approx(a[k], rel=1e-12) if num else a[k]), (kind, k)
    nominal = [r for r in rows["serial"] if r["gains"] == "nominal"]
    assert len(rows["serial"]) == 4 and not any(r["error"] for r in rows["serial"])
    # The ASE section's closed-loop flutter point, exact frequency domain with Theodorsen's Q(ik) computed here
    # (the case's tables are sampled from it): the state space is within 0.04 % (limit 0.1 %), the verifier's
    # exact point on the tables within 1e-5 (the tables' interpolation; limit 1e-4).
    q_ref = exact_flutter(ase_exact, 3e5).q_f
    for r in nominal:
        assert r["q_f"] == pytest.approx(q_ref, rel=1e-3)
        assert r["q_f_exact"] == pytest.approx(q_ref, rel=1e-4) and r["verified"]
        # FM is judged on the exact lowest instability (here the flutter point: the section has no divergence).
        assert r["FM"] == pytest.approx((r["q_f_exact"] - r["q_design"]) / r["q_design"], rel=1e-12)
    table = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    # The table keeps 10 significant digits.
    assert len(table) == 4 and float(table[0]["q_f"]) == pytest.approx(rows["serial"][0]["q_f"], rel=1e-10)
    assert (tmp_path / "sweep.png").stat().st_size > 5000


def test_parquet_output(tmp_path):
    import pyarrow.parquet as pq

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


def test_cli_json(tmp_path, ase_exact):
    p = _spec(tmp_path)
    r = subprocess.run(
        [sys.executable, "-m", "omase.cli", "sweep", str(p), "--json"], capture_output=True, text=True, cwd=ROOT
    )
    # Some conditions are not cleared (q_d = 50 kPa leaves FM < 0.44; the open loop has no margins to show):
    # a clearance command that ran to the end exits 3 then (docs/conventions.md).
    assert r.returncode == 3, r.stderr
    rows = json.loads(r.stdout)["rows"]
    assert len(rows) == 4 and "conditions" in r.stderr and not any(r["error"] for r in rows)
    # Each verdict against the exact frequency-domain answers of the section (Theodorsen): FM >= 0.44 from the
    # exact q_f, and for the closed loop every exact broken-loop margin beyond 6 dB / 60 deg.
    from omase.stability.frequency_domain import exact_flutter, exact_margins

    for row in rows:
        G = np.zeros((1, 1)) if row["gains"] == "open loop" else ase_exact.G
        s = ase_exact.with_gains(G)
        fm_ok = (exact_flutter(s, 3e5).q_f - row["q_design"]) / row["q_design"] >= 0.44
        ok = fm_ok
        if G.any():
            m = exact_margins(s, row["q_design"], 0, 0)
            ok = ok and all(abs(v[0]) >= (6.0 if k.startswith("gm") else 60.0) for k, v in m.items() if v is not None)
        assert row["cleared"] == ok and row["verified"], row
