"""Dynamic control laws (omase.control_law): block realisations against their transfer functions, realisation
derivatives against FD, the augmented state-space model against the exact frequency-domain solution (whose
filters are the blocks' transfer functions, not the realisation), derivatives with respect to every filter
parameter against central differences of the full solver, and the case file."""

from __future__ import annotations

import re

import numpy as np
import pytest

from omase.analysis import model_of, sensitivities
from omase.case import CaseError, Sensor, load_case, save_case
from omase.control_law import Block, ControlLaw, Loop, series
from omase.stability.flutter import flutter, matched_flutter
from omase.stability.frequency_domain import FDSystem, exact_flutter, exact_margins, exact_matched
from omase.stability.margins import margins
from omase_test_support import CASES

ALL_BLOCKS = [
    Block("gain", {"k": -0.5}),
    Block("notch", {"omega": 70.0, "zeta_zero": 0.05, "zeta_pole": 0.5}),
    Block("lowpass2", {"omega": 150.0, "zeta": 0.7}),
    Block("lowpass1", {"omega": 40.0}),
    Block("washout", {"omega": 2.0}),
    Block("leadlag", {"omega_zero": 10.0, "omega_pole": 50.0}),
    Block("tf", {"num": [2.0, 3.0], "den": [1.5, 4.0, 9.0]}),
]


def _tf(A, B, C, D, s):
    return complex((C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D)[0, 0]) if A.size else complex(D[0, 0])


def _written(kind, p, s):
    """Each block's transfer function as the engineer writes it (the reference)."""
    return {
        "gain": lambda: p["k"],
        "notch": lambda: (
            (s * s + 2 * p["zeta_zero"] * p["omega"] * s + p["omega"] ** 2)
            / (s * s + 2 * p["zeta_pole"] * p["omega"] * s + p["omega"] ** 2)
        ),
        "lowpass2": lambda: p["omega"] ** 2 / (s * s + 2 * p["zeta"] * p["omega"] * s + p["omega"] ** 2),
        "lowpass1": lambda: p["omega"] / (s + p["omega"]),
        "washout": lambda: s / (s + p["omega"]),
        "leadlag": lambda: (s / p["omega_zero"] + 1) / (s / p["omega_pole"] + 1),
        "tf": lambda: np.polyval(p["num"], s) / np.polyval(p["den"], s),
    }[kind]()


@pytest.mark.parametrize("block", ALL_BLOCKS, ids=lambda b: b.kind)
def test_each_block_realises_its_transfer_function(block):
    A, B, C, D = block.realise()
    for s in (0.0, 0.3j, 7j, 70j, 300j, 1 + 2j):
        assert _tf(A, B, C, D, s) == pytest.approx(_written(block.kind, block.params, s), rel=1e-12, abs=1e-14)


def test_a_chain_is_the_product_and_its_derivatives_are_the_finite_differences():
    lp = Loop(0, 0, ALL_BLOCKS)
    A, B, C, D = lp.realise()
    for s in (0.5j, 20j, 200j):
        want = np.prod([_written(b.kind, b.params, s) for b in ALL_BLOCKS])
        assert _tf(A, B, C, D, s) == pytest.approx(want, rel=1e-12)
    law = ControlLaw([lp])
    d = lp.derivatives()
    s = 20j
    M = np.linalg.inv(s * np.eye(A.shape[0]) - A)
    for name, li, key in law.parameters(["a"], ["y"]):
        dA, dB, dC, dD = d[key]
        analytic = complex((dC @ M @ B + C @ M @ dA @ M @ B + C @ M @ dB + dD)[0, 0])
        v = law.value(li, key)
        h = 1e-6 * max(abs(v), 1.0)
        fd = (
            _tf(*law.with_value(li, key, v + h).loops[0].realise(), s)
            - _tf(*law.with_value(li, key, v - h).loops[0].realise(), s)
        ) / (2 * h)
        assert analytic == pytest.approx(fd, rel=1e-7, abs=1e-12), name  # seen 5e-9


def test_series_of_one_block_is_the_block():
    b = ALL_BLOCKS[1].realise()
    for x, y in zip(series([b]), b):
        assert np.array_equal(x, y)


@pytest.fixture(scope="module")
def ase():
    return load_case(CASES / "ase.yaml")


def _two_loop_model(ase):
    """The ASE section with two filtered loops: pitch rate through a roll-off and a notch, plunge acceleration
    through a washout and a first-order low-pass (stable at 40 kPa, where the margins exist)."""
    m = model_of(ase)
    m = m.with_(
        sensors=m.sensors + [Sensor("plunge_acc", "acceleration", np.array([1.0, 0.3]))],
        G=np.array([[0.03, 1e-3]]),
    )
    law = ControlLaw(
        [
            Loop(0, 0, [Block("lowpass2", {"omega": 300.0, "zeta": 0.7}), ALL_BLOCKS[1].with_value("omega", 120.0)]),
            Loop(0, 1, [Block("washout", {"omega": 3.0}), Block("lowpass1", {"omega": 80.0})]),
        ]
    )
    return m.with_(law=law)


def test_a_unit_gain_block_changes_nothing(ase):
    m = model_of(ase)
    a = flutter(m, 1.5e5)
    b = flutter(m.with_(law=ControlLaw([Loop(0, 0, [Block("gain", {"k": 1.0})])])), 1.5e5)
    assert b.q_f == pytest.approx(a.q_f, rel=1e-10) and b.omega_f == pytest.approx(a.omega_f, rel=1e-10)


def test_filtered_loops_agree_with_the_exact_solution(ase):
    """The exact solution closes the loops with K(s) = G o F(s), F the blocks' transfer functions; the state space
    with the realised filter states. Seen: q_f 0.015 %, margins 0.001 dB and 0.012 deg, matched V 0.001 %."""
    m = _two_loop_model(ase)
    sx = FDSystem.from_model(m)
    fr = flutter(m, 3e5)
    ex = exact_flutter(sx, 3e5)
    assert fr.q_f == pytest.approx(ex.q_f, rel=5e-4) and fr.omega_f == pytest.approx(ex.omega_f, rel=5e-4)
    mr = margins(m, 4e4)
    assert mr.stable
    checked = 0
    for lp in mr.loops:
        e = exact_margins(sx, 4e4, lp.i, lp.j)
        for key in ("gm_pos", "gm_neg", "pm_pos", "pm_neg"):
            v = getattr(lp, key).value
            assert (v is None) == (e[key] is None), (lp.j, key)
            if v is not None:
                assert v == pytest.approx(e[key][0], abs=0.005 if key.startswith("gm") else 0.05), (lp.j, key)
                checked += 1
    assert checked == 5  # pitch GM+, PM-; plunge GM+, PM+, PM-
    mf, em = matched_flutter(m, 1.225, 3e5), exact_matched(sx, 1.225, 3e5)
    assert mf.V_f == pytest.approx(em.V_f, rel=1e-4)


def test_every_filter_parameter_derivative_matches_central_differences(ase):
    """dq_f, domega_f and every margin with respect to every block parameter, the gains and the sensor rows (the
    filters carry the sensor rows too), against central differences of the full solver."""
    m = _two_loop_model(ase)
    q_d = 4e4
    d = sensitivities(m, 3e5, q_d)["d"]
    names = ["q_f", "omega_f", "gm_pos_db[0,0]", "gm_pos_db[0,1]", "pm_pos_deg[0,1]", "pm_neg_deg[0,1]"]
    assert set(names) <= set(d)

    def outputs(mm):
        fr = flutter(mm, 3e5)
        lps = {(lp.i, lp.j): lp for lp in margins(mm, q_d, pencil=fr.pencil).loops}
        return {
            "q_f": fr.q_f,
            "omega_f": fr.omega_f,
            "gm_pos_db[0,0]": lps[0, 0].gm_pos.value,
            "gm_pos_db[0,1]": lps[0, 1].gm_pos.value,
            "pm_pos_deg[0,1]": lps[0, 1].pm_pos.value,
            "pm_neg_deg[0,1]": lps[0, 1].pm_neg.value,
        }

    acts, sens = [a.surface for a in m.actuators], [s.name for s in m.sensors]
    law = m.law
    cases = []
    for name, li, key in law.parameters(acts, sens):
        v = law.value(li, key)
        h = 1e-6 * abs(v)
        cases.append(
            (name, m.with_(law=law.with_value(li, key, v + h)), m.with_(law=law.with_value(li, key, v - h)), h)
        )
    for j, s in enumerate(m.sensors):
        for k in range(m.n):
            rows = []
            for sign in (1, -1):
                row = s.modal.copy()
                row[k] += sign * 1e-6
                sensors = list(m.sensors)
                sensors[j] = Sensor(s.name, s.kind, row)
                rows.append(m.with_(sensors=sensors))
            cases.append((f"sensor[{s.name}].c[{k}]", *rows, 1e-6))
    for j in range(2):
        Gp, Gm = m.G.copy(), m.G.copy()
        Gp[0, j] += 1e-7
        Gm[0, j] -= 1e-7
        cases.append((f"G[0,{j}]", m.with_(G=Gp), m.with_(G=Gm), 1e-7))
    assert len(cases) == 7 + 4 + 2  # 7 filter parameters, 2 x 2 sensor entries, 2 gains
    worst = 0.0
    for name, mp, mm, h in cases:
        p, q = outputs(mp), outputs(mm)
        for o in names:
            fd = (p[o] - q[o]) / (2 * h)
            # Relative error, with a floor of 1e-8 of the output per unit of the variable (round-off of the FD).
            worst = max(worst, abs(d[o][name] - fd) / (abs(fd) + 1e-8 * abs(p[o])))
    assert worst < 2e-6  # seen 3.7e-7


def test_the_case_file_carries_the_law_and_refuses_bad_blocks(tmp_path):
    case = load_case(CASES / "ase_filtered.yaml")
    assert case.law is not None and case.law.loops[0].blocks[0].kind == "lowpass2"
    again = load_case(save_case(case, tmp_path / "again.yaml"))
    assert again.law.loops[0].blocks[0].params == case.law.loops[0].blocks[0].params
    text = (CASES / "ase_filtered.yaml").read_text()
    bad = {
        "lowpass2: {omega: 600.0, zeta: 0.7}": ("lowpass2: {omega: -600.0, zeta: 0.7}", "lowpass2.omega"),
        "sensor: pitch_rate\n": ("sensor: pitch_rte\n", "control.law[0].sensor"),
        "    - lowpass2": ("    - bandpass", "control.law[0].blocks[0]"),
    }
    for old, (new, field) in bad.items():
        assert old in text
        p = tmp_path / "bad.yaml"
        p.write_text(text.replace(old, new, 1))
        (tmp_path / "ase_filtered.npz").write_bytes((CASES / "ase_filtered.npz").read_bytes())
        with pytest.raises(CaseError) as e:
            load_case(p)
        assert field in str(e.value), str(e.value)
    p.write_text(text.replace("lowpass2: {omega: 600.0, zeta: 0.7}", "tf: {num: [1.0, 0.0, 0.0], den: [1.0, 1.0]}"))
    with pytest.raises(CaseError, match="improper"):
        load_case(p)
    p.write_text(text.replace("lowpass2: {omega: 600.0, zeta: 0.7}", "tf: {num: [1.0], den: [1.0, -1.0]}"))
    with pytest.raises(CaseError, match="unstable or marginal pole"):
        load_case(p)


def test_the_filtered_case_is_verified_and_its_filter_costs_gain_margin():
    """The committed filtered case: the roll-off costs gain and phase margin against the unfiltered section
    (exact broken-loop margins of both, computed here)."""
    from omase.verification import verify

    filt, plain = load_case(CASES / "ase_filtered.yaml"), load_case(CASES / "ase.yaml")
    m = model_of(filt)
    v = verify(m, flutter(m, filt.q_max), margins(m, filt.q_design))
    assert v.ok, v.problems
    ef = exact_margins(FDSystem.from_case(filt), filt.q_design, 0, 0)
    ep = exact_margins(FDSystem.from_case(plain), plain.q_design, 0, 0)
    assert ef["gm_pos"][0] < ep["gm_pos"][0] - 1.0 and ef["pm_pos"][0] < ep["pm_pos"][0] - 10.0


# --- a law given as matrices (control.law: {npz: ...}) ----------------------------------------------------------


def _matrix_case_and_chains():
    """``ase_matrix`` (one compensator, two states, shared by both flap halves, gains folded into Cc) and the same
    law written independently as two filter chains (``lowpass2`` in each loop, gains 0.045 and 0.015)."""
    from omase.fits import load_or_fit
    from omase.statespace import ASEModel

    case = load_case(CASES / "ase_matrix.yaml")
    rfa = load_or_fit(case)
    mm = ASEModel.from_case(case, rfa)
    chain = ControlLaw([Loop(i, 0, [Block("lowpass2", {"omega": 600.0, "zeta": 0.7})]) for i in (0, 1)])
    mc = mm.with_(law=chain, G=np.array([[0.045], [0.015]]))
    return case, mm, mc


def test_a_law_given_as_matrices_equals_the_same_law_as_filter_chains():
    """Same transfer functions, two realisations (the matrices in a non-canonical basis, one ss block per loop;
    the chains in controllable canonical form): every state-space answer agrees to round-off (seen: q_f 6e-15,
    margins 1.7e-12 deg, disk 7e-16), and so do the exact answers of the tabulated Q(ik) (seen 1.3e-15)."""
    from omase.stability.disk import disk_analysis

    case, mm, mc = _matrix_case_and_chains()
    Ac, Bc, Cc, Dc = mm.law.matrices
    for s in (0.0, 5j, 180j, 2e3j):  # the law's K(s) = Dc + Cc (sI - Ac)^-1 Bc, written out here
        K = Dc + Cc @ np.linalg.solve(s * np.eye(2) - Ac, Bc)
        assert np.allclose(mm.G * mm.law.response(s, (2, 1)), K, rtol=1e-12, atol=0)
        assert np.allclose(mc.G * mc.law.response(s, (2, 1)), K, rtol=1e-12, atol=0)
    fa, fb = flutter(mm, case.q_max), flutter(mc, case.q_max)
    assert fa.q_f == pytest.approx(fb.q_f, rel=1e-12) and fa.omega_f == pytest.approx(fb.omega_f, rel=1e-12)
    for la, lb in zip(margins(mm, case.q_design).loops, margins(mc, case.q_design).loops):
        for key in ("gm_pos", "pm_pos", "pm_neg"):
            a, b = getattr(la, key).value, getattr(lb, key).value
            assert (a is None) == (b is None) and (a is None or a == pytest.approx(b, abs=1e-10)), key
    da, db = disk_analysis(mm, case.q_design), disk_analysis(mc, case.q_design)
    assert da.multi.alpha == pytest.approx(db.multi.alpha, rel=1e-11)
    ea = exact_flutter(FDSystem.from_case(case), case.q_max)
    eb = exact_flutter(FDSystem.from_model(mc), case.q_max)
    assert ea.q_f == pytest.approx(eb.q_f, rel=1e-13)
    assert fa.q_f == pytest.approx(ea.q_f, rel=1e-3)  # the fit's error (seen 4.0e-4)


def test_derivatives_with_respect_to_the_law_matrices_match_central_differences():
    """Every entry of Ac, Bc, Cc, Dc (an Ac or Bc entry is shared by both loops) and the sensor row (through both
    loops' Bc): q_f, omega_f, the margins of both loops and the disk margins (each loop and both at once) against
    central differences of the whole solver."""
    from omase.stability.disk import disk_analysis

    case, m, _ = _matrix_case_and_chains()
    q_d = case.q_design
    d = sensitivities(m, case.q_max, q_d)["d"]
    names = ["q_f", "omega_f", "gm_pos_db[0,0]", "gm_pos_db[1,0]", "pm_pos_deg[0,0]", "pm_neg_deg[0,0]"]
    names += ["disk_alpha[0,0]", "disk_alpha[1,0]", "disk_alpha"]

    def outputs(mm):
        fr = flutter(mm, case.q_max)
        lps = {(lp.i, lp.j): lp for lp in margins(mm, q_d, pencil=fr.pencil).loops}
        dr = disk_analysis(mm, q_d)
        return {
            "q_f": fr.q_f,
            "omega_f": fr.omega_f,
            "gm_pos_db[0,0]": lps[0, 0].gm_pos.value,
            "gm_pos_db[1,0]": lps[1, 0].gm_pos.value,
            "pm_pos_deg[0,0]": lps[0, 0].pm_pos.value,
            "pm_neg_deg[0,0]": lps[0, 0].pm_neg.value,
            "disk_alpha[0,0]": dr.loops[0].alpha,
            "disk_alpha[1,0]": dr.loops[1].alpha,
            "disk_alpha": dr.multi.alpha,
        }

    acts, sens = [a.surface for a in m.actuators], [s.name for s in m.sensors]
    params = m.law.parameters(acts, sens)
    assert [n for n, _, _ in params][:2] == ["law.Ac[0,0]", "law.Ac[0,1]"] and len(params) == 4 + 2 + 4 + 2
    cases = []
    for name, li, key in params:
        v = m.law.value(li, key)
        h = 1e-6 * abs(v) if v else 1e-7
        cases.append(
            (name, v, h, m.with_(law=m.law.with_value(li, key, v + h)), m.with_(law=m.law.with_value(li, key, v - h)))
        )
    s = m.sensors[0]
    for k in range(m.n):  # the sensor row enters through both loops' Bc
        rows = []
        for sign in (1, -1):
            row = s.modal.copy()
            row[k] += sign * 1e-6
            rows.append(m.with_(sensors=[Sensor(s.name, s.kind, row)]))
        cases.append((f"sensor[{s.name}].c[{k}]", s.modal[k], 1e-6, *rows))
    worst = 0.0
    for name, v, h, mp, mq in cases:
        p, q = outputs(mp), outputs(mq)
        for o in names:
            fd = (p[o] - q[o]) / (2 * h)
            # Relative error, with a floor of 1e-8 of the output per unit of the variable (round-off of the FD).
            worst = max(worst, abs(d[o][name] - fd) / (abs(fd) + 1e-8 * abs(p[o]) / max(abs(v), 1e-3)))
    assert worst < 2e-6  # seen 7.4e-7 (omega_f by Ac[1,1])


def test_the_case_file_carries_a_law_as_matrices_and_refuses_bad_ones(tmp_path):
    import shutil

    case = load_case(CASES / "ase_matrix.yaml")
    again = load_case(save_case(case, tmp_path / "again.yaml"))
    assert all(np.array_equal(a, b) for a, b in zip(case.law.matrices, again.law.matrices))
    assert np.array_equal(again.G, case.G)
    Ac, Bc, Cc, Dc = case.law.matrices
    for f in ("ase_matrix.yaml", "ase_matrix.npz"):
        shutil.copy(CASES / f, tmp_path / f)
    bad = {
        "Bc": (dict(Ac=Ac, Bc=np.zeros((3, 1)), Cc=Cc, Dc=Dc), "Bc.*shape"),
        "unstable": (dict(Ac=-Ac, Bc=Bc, Cc=Cc, Dc=Dc), "Ac.*unstable"),
        "partial": (dict(Ac=Ac, Bc=Bc, Dc=Dc), "Cc.*together"),
        "unknown": (dict(Ac=Ac, Bc=Bc, Cc=Cc, Dc=Dc, G=Dc), "unknown array"),
        "nan": (dict(Ac=Ac, Bc=Bc, Cc=Cc * np.nan, Dc=Dc), "Cc.*NaN"),
        "size": (dict(Ac=-np.eye(1001), Bc=np.ones((1001, 1)), Cc=np.ones((2, 1001)), Dc=Dc), "Ac.*2002 states"),
    }
    for what, (arrays, match) in bad.items():
        np.savez(tmp_path / "ase_matrix.law.npz", **arrays)
        with pytest.raises(CaseError) as e:
            load_case(tmp_path / "ase_matrix.yaml")
        assert re.search(match, str(e.value)), (what, str(e.value))
    np.savez(tmp_path / "ase_matrix.law.npz", Ac=Ac, Bc=Bc, Cc=Cc, Dc=Dc)
    text = (tmp_path / "ase_matrix.yaml").read_text()
    (tmp_path / "x.yaml").write_text(text.replace("law: {npz: ase_matrix.law.npz}", "law: {npz: l.npz, k: 1}"))
    with pytest.raises(CaseError, match="control.law.*unknown key"):
        load_case(tmp_path / "x.yaml")
