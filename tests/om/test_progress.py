"""Long runs show progress: one line per driver evaluation and per verification round, quiet when not asked."""

from __future__ import annotations

import re

import openmdao.api as om

from omase.case import load_case
from omase.om import optimise_verified
from omase.om import progress as progress_mod
from omase_test_support import ASE2_SPEC, CASES

SPEC = dict(ASE2_SPEC, constraints={"gm_pos_db": {"lower": 6.0}})


def _slsqp():
    return om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=3, disp=False)


def test_every_evaluation_and_round_is_said(monkeypatch):
    lines: list[str] = []
    res = optimise_verified(load_case(CASES / "ase2.yaml"), _slsqp, progress=lines.append, max_refits=0, **SPEC)
    evals = [ln for ln in lines if re.match(r"round 0, evaluation \d+: J = [-0-9.e+]+; active: .+; \d+ s$", ln)]
    assert len(evals) == res.driver.result.model_evals  # one line per evaluation the driver made
    assert any(ln.startswith("round 0: ") for ln in lines)  # and the verification round's verdict


def test_the_process_sink_serves_when_no_callable_is_given_and_silence_is_the_default(monkeypatch):
    lines: list[str] = []
    monkeypatch.setattr(progress_mod, "_SINK", None)
    optimise_verified(load_case(CASES / "ase2.yaml"), _slsqp, max_refits=0, verify=False, **SPEC)
    progress_mod.set_sink(lines.append)
    try:
        optimise_verified(load_case(CASES / "ase2.yaml"), _slsqp, max_refits=0, verify=False, **SPEC)
    finally:
        progress_mod.set_sink(None)
    assert lines and all("evaluation" in ln for ln in lines)


def test_a_refit_that_cannot_hold_at_the_design_ends_the_run_unverified(monkeypatch):
    """No fit within the lag limit holds at the design SLSQP reached: another full optimisation on such a fit
    cannot verify what it finds either, so the loop ends after that round and says why (the steepest descent
    goes back to its last verified design instead)."""
    from types import SimpleNamespace

    from omase.om import verified as verified_mod
    from omase.verification import unverified

    calls = []
    monkeypatch.setattr(verified_mod, "verify_design", lambda p, tol=None: unverified("q_f = 1 (state space) vs 2"))

    def no_fit_holds(case, **kw):
        calls.append(kw)
        return SimpleNamespace(lags=SimpleNamespace(size=8)), SimpleNamespace(met=False, critical_k=[0.03])

    monkeypatch.setattr(verified_mod, "auto_fit", no_fit_holds)
    res = optimise_verified(load_case(CASES / "ase2.yaml"), _slsqp, max_refits=3, **SPEC)
    assert len(calls) == 1 and len(res.rounds) == 1 and not res.verified
    assert res.message.startswith("stopped: no fit with up to the maximum number of lags holds at the final design")
    assert "does not meet the tolerance there either" in res.rounds[0].refit
