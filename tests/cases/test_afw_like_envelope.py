"""The AFW-like wing's envelope cases (cases/afw_like/generate.py --envelope): the same wing at Mach 0.7 and 0.8,
each with its own doublet-lattice tables and a verified fit, for the multi-condition study (study_envelope.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omase.case import load_case
from omase.cli import main
from omase_test_support import ROOT

HERE = ROOT / "cases" / "afw_like"
MACHS = {0.7: HERE / "afw_like_mach0.7.yaml", 0.8: HERE / "afw_like_mach0.8.yaml", 0.9: HERE / "afw_like.yaml"}


def test_envelope_cases_are_the_wing_at_other_mach_numbers():
    """Structure, control and tables' k are the Mach 0.9 case's (the modes computed again on another machine: equal
    to the eigen-solver's round-off, seen up to 2.4e-12 of the largest entry (Bs = 2 zeta omega, omega the root of
    an eigenvalue), with the same signs: the gyro's row too); V = M a with the Mach 0.9
    case's speed of sound a = V / 0.9; the steady aerodynamic stiffness grows with Mach (subsonic compressibility,
    Prandtl-Glauert)."""
    base = load_case(MACHS[0.9])
    steady = {}
    for mach, path in MACHS.items():
        c = load_case(path)
        for k in ("Ms", "Ks", "Bs", "Mc", "k", "G"):
            a, b = getattr(c, k), getattr(base, k)
            assert np.allclose(a, b, rtol=1e-10, atol=1e-10 * max(np.abs(b).max(), 1e-300)), (mach, k)
        assert np.allclose(c.sensors[0].modal, base.sensors[0].modal, rtol=1e-10)
        assert [a.surface for a in c.actuators] == [a.surface for a in base.actuators]
        assert (c.q_design, c.q_max) == (base.q_design, base.q_max)
        assert c.V == pytest.approx(mach * base.V / 0.9, rel=1e-15)
        assert f"Mach {mach:g}" in c.name
        steady[mach] = float(np.linalg.norm(c.Qs[0].real))
    assert steady[0.7] < steady[0.8] < steady[0.9]


@pytest.mark.parametrize("mach", [0.7, 0.8])
def test_envelope_cases_fits_are_verified(mach, capsys):
    """Each case's stored automatic fit holds at its own gains: flutter within the exact check's tolerance."""
    assert main(["flutter", str(MACHS[mach]), "--json"]) == 0
    v = json.loads(capsys.readouterr().out)["verification"]
    assert v["ok"], v["problems"]


def test_the_committed_envelope_design_is_cleared_at_every_mach_on_the_exact_solution():
    """reports/afw_like/envelope.json's design for the three Mach numbers together claims to be cleared at each: its
    gains on each condition's own tables (the exact frequency-domain solution, no fit) keep the lowest instability
    of any kind at or above (1 + 0.44) q_d and every margin of both roll-rate loops outside 6 dB / 60 deg, and the
    record's exact numbers are these (to 1e-6: the exact solver converges to 1e-9 and better)."""
    from omase.stability.frequency_domain import FDSystem, exact_flutter, exact_margins

    records = json.loads((ROOT / "reports" / "afw_like" / "envelope.json").read_text())
    together = next(r for r in records if r["design"] == "Mach 0.7, 0.8, 0.9 together")
    assert together["verified"] and together["cleared"]
    G = np.array(together["G"], float)
    assert {c["mach"] for c in together["conditions"]} == set(MACHS)
    for c in together["conditions"]:
        case = load_case(MACHS[c["mach"]])
        sysx = FDSystem.from_case(case, G)
        ex = exact_flutter(sysx, case.q_max)
        q_inst = min(q for q in (ex.q_f, ex.divergence_q) if q is not None)
        assert q_inst >= 1.44 * case.q_design, (c["mach"], q_inst)
        assert c["record"]["lowest_instability"]["q_exact"] == pytest.approx(q_inst, rel=1e-6)
        for i, name in ((1, "TE_in"), (3, "TE_out")):
            m = exact_margins(sysx, case.q_design, i, 0)
            rec = next(x for x in c["record"]["margins"] if x["actuator"] == name)
            for key, unit, ok in (
                ("gm_pos", "db", lambda v: v >= 6.0),
                ("gm_neg", "db", lambda v: v <= -6.0),
                ("pm_pos", "deg", lambda v: v >= 60.0),
                ("pm_neg", "deg", lambda v: v <= -60.0),
            ):
                v = None if m.get(key) is None else m[key][0]
                assert (v is None) == (rec[f"{key}_{unit}_exact"] is None), (c["mach"], name, key)
                if v is not None:
                    assert ok(v), (c["mach"], name, key, v)
                    assert rec[f"{key}_{unit}_exact"] == pytest.approx(v, rel=1e-6), (c["mach"], name, key)
