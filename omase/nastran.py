"""Import a NASTRAN SOL 145 run (deck, QHH in OP4, f06) as an omase-case/1 (extra ``nastran``).

- QHH from ASCII or binary OP4 through pyNastran (1.3.4 returns ``{name: (form, array)}`` or, for
  repeated names, ``(forms, arrays)`` lists; 1.4.x returns Matrix objects with ``.data``).
- The matrices are in MKAERO order: each MKAERO1 card gives every Mach at its reduced frequencies,
  Mach by Mach; MKAERO2 gives (Mach, k) pairs.
- Generalized mass and stiffness from the f06's last real-eigenvalue table (first n modes);
  eigenvalues that are numerically zero are rigid-body modes (stiffness exactly 0).
- Signs and k (docs/conventions.md): NASTRAN's QHH is the generalized force, so ``Qs = -QHH``;
  NASTRAN's k = omega (refc/2)/V, so ``b = refc/2`` from AERO and k is used as it is.
- k = 0 is needed for the rational fit: when the lowest tabulated k is positive, Q(0) is the real
  part at the lowest k (its error is O(k_min^2); the case name says so).
- TABDMP1 modal damping is applied only when SDAMP selects it in the case control, as NASTRAN does.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from .case import Case
from .errors import CaseError


def _pynastran():
    try:
        import pyNastran  # noqa: F401
        from pyNastran.bdf.bdf import BDF
        from pyNastran.op4.op4 import OP4
    except ImportError:
        raise CaseError(
            "pyNastran", "", "not installed: the NASTRAN import needs pip install 'omase[nastran]'"
        ) from None
    return BDF, OP4


def _quiet_log():
    """pyNastran's messages go nowhere: its logger prints INFO lines on stdout, which is the command's answer (a
    garbage OP4 printed 'rc2 big=...'); what went wrong reaches the user as omase's one-line error."""
    log = logging.getLogger("omase.pyNastran")
    if not log.handlers:
        log.addHandler(logging.NullHandler())
        log.propagate = False
    return log


def read_op4_matrices(path: str | Path, name: str = "QHH") -> list[np.ndarray]:
    """All matrices called ``name`` in an OP4 file, in file order (both pyNastran APIs)."""
    _, OP4 = _pynastran()
    path = Path(path)
    if not path.is_file():
        raise CaseError(str(path), "", "file not found")
    try:
        result = OP4(log=_quiet_log()).read_op4(str(path))
    except Exception as exc:
        raise CaseError(str(path), "", f"not a readable OP4 file ({exc})") from None
    if name not in result:
        raise CaseError(str(path), name, f"no matrix {name!r} (found: {', '.join(result)})")
    v = result[name]
    if isinstance(v, tuple) and len(v) == 2:  # pyNastran 1.3.x: (form, array) or (forms, arrays)
        data = v[1]
        mats = data if isinstance(data, list) else [data]
    elif isinstance(v, list):  # 1.4.x: list of Matrix objects
        mats = [m.data for m in v]
    else:  # 1.4.x: one Matrix, whose data may itself be a list
        mats = v.data if isinstance(v.data, list) else [v.data]
    return [np.asarray(m.toarray() if hasattr(m, "toarray") else m, complex) for m in mats]


def read_f06_eigenvalues(path: str | Path) -> np.ndarray:
    """The last REAL EIGENVALUES table of an f06.

    Rows: (mode, eigenvalue, radians, cycles, generalized mass, generalized stiffness).
    """
    path = Path(path)
    if not path.is_file():
        raise CaseError(str(path), "", "file not found")
    lines = path.read_text(errors="replace").splitlines()
    starts = [i for i, line in enumerate(lines) if "R E A L   E I G E N V A L U E S" in line]
    if not starts:
        raise CaseError(str(path), "REAL EIGENVALUES", "no real eigenvalue table in the f06")
    rows = []
    num = re.compile(
        r"^\s*(\d+)\s+(\d+)\s+([-+0-9.E]+)\s+([-+0-9.E]+)\s+([-+0-9.E]+)\s+([-+0-9.E]+)\s+([-+0-9.E]+)\s*$"
    )
    for line in lines[starts[-1] + 1 :]:
        m = num.match(line)
        if m:
            rows.append([float(m.group(1))] + [float(m.group(k)) for k in range(3, 8)])
        elif rows and line.strip():
            break
    if not rows:
        raise CaseError(str(path), "REAL EIGENVALUES", "the eigenvalue table has no rows")
    return np.array(rows)


def _mkaero_order(model) -> list[tuple[float, float]]:
    pairs: list[tuple[float, float]] = []
    for card in model.mkaeros:
        if card.type == "MKAERO1":
            for mach in card.machs:
                for k in card.reduced_freqs:
                    pairs.append((float(mach), float(k)))
        else:  # MKAERO2: (Mach, k) pairs
            for mach, k in zip(card.machs, card.reduced_freqs):
                pairs.append((float(mach), float(k)))
    return pairs


def _modal_damping(model, omega: np.ndarray, mass: np.ndarray, file: str) -> np.ndarray | None:
    """Bs from TABDMP1 when SDAMP selects it (g: B = g w m; CRIT: 2 zeta w m; Q: w m / Q)."""
    ids = set()
    for sub in model.case_control_deck.subcases.values() if model.case_control_deck else []:
        for key in ("SDAMPING", "SDAMP"):  # pyNastran stores SDAMP as SDAMPING
            if key in sub.params:
                ids.add(int(sub.params[key][0]))
    if not ids:
        return None
    if len(ids) > 1:
        raise CaseError(file, "SDAMP", f"subcases select different damping tables {sorted(ids)}; import one subcase")
    tid = ids.pop()
    tables = getattr(model, "tables_sdamping", {})
    if tid not in tables:
        raise CaseError(file, "SDAMP", f"TABDMP1 {tid} not in the deck")
    t = tables[tid]
    f = omega / (2 * np.pi)
    val = np.interp(f, np.asarray(t.x, float), np.asarray(t.y, float))
    kind = getattr(t, "Type", "G")
    if kind == "CRIT":
        return np.diag(2 * val * omega * mass)
    if kind == "Q":
        return np.diag(np.where(val > 0, omega * mass / np.where(val > 0, val, 1), 0.0))
    return np.diag(val * omega * mass)


def import_nastran(
    deck: str | Path,
    op4: str | Path,
    f06: str | Path,
    mach: float,
    units: str = "SI",
    name: str | None = None,
    velocity: float | None = None,
) -> Case:
    """An omase case from a SOL 145 deck, its QHH (OP4) and its f06, at Mach number ``mach``.

    The reference speed and q range come from the deck's FLUTTER/FLFACT cards at that Mach number (the highest
    velocity, and 1.5 times it for q_max), or from ``velocity`` when given."""
    BDF, _ = _pynastran()
    deck = Path(deck)
    if not deck.is_file():
        raise CaseError(str(deck), "", "file not found")
    model = BDF(log=_quiet_log())
    try:
        model.read_bdf(str(deck), xref=False)
    except Exception as exc:
        raise CaseError(str(deck), "", f"pyNastran could not read the deck ({exc})") from None
    if model.aero is None:
        raise CaseError(str(deck), "AERO", "missing (refc gives the reference semichord b = refc/2)")
    b = float(model.aero.cref) / 2.0
    pairs = _mkaero_order(model)
    if not pairs:
        raise CaseError(str(deck), "MKAERO1", "no MKAERO1/MKAERO2 card")
    mats = read_op4_matrices(op4)
    if len(mats) != len(pairs):
        raise CaseError(
            str(op4), "QHH", f"{len(mats)} matrices but the MKAERO cards define {len(pairs)} (Mach, k) pairs"
        )
    machs = sorted({m for m, _ in pairs})
    sel = [i for i, (m, _) in enumerate(pairs) if np.isclose(m, mach, rtol=0, atol=1e-9)]
    if not sel:
        raise CaseError(
            str(deck), "MKAERO1", f"Mach {mach:g} not tabulated (Machs: {', '.join(f'{m:g}' for m in machs)})"
        )
    ks = np.array([pairs[i][1] for i in sel])
    order = np.argsort(ks)
    k = ks[order]
    QHH = np.array([mats[sel[i]] for i in order])
    n = QHH.shape[1]
    eig = read_f06_eigenvalues(f06)
    if eig.shape[0] < n:
        raise CaseError(str(f06), "REAL EIGENVALUES", f"{eig.shape[0]} modes listed but QHH is {n} x {n}")
    lam, mass, stiff = eig[:n, 1], eig[:n, 4], eig[:n, 5]
    rigid = np.abs(lam) < 1e-8 * np.abs(lam).max()
    stiff = np.where(rigid, 0.0, stiff)
    omega = np.sqrt(np.maximum(stiff / mass, 0.0))
    Qs = -QHH  # NASTRAN's QHH is the generalized force (docs/conventions.md)
    note = ""
    if k[0] > 0:
        k = np.concatenate([[0.0], k])
        Qs = np.concatenate([Qs[:1].real.astype(complex), Qs])
        note = f"; Q(0) from the real part at k = {k[1]:g}"
    Bs = _modal_damping(model, omega, mass, str(deck))
    # Reference speed and q range from the deck's flutter velocities at this Mach, where given.
    # FLFACT densities are ratios to AERO's rho_ref.
    V, rho = None, float(model.aero.rho_ref)
    for fl in model.flutters.values():
        facts = model.flfacts
        ids = (fl.mach, fl.reduced_freq_velocity, fl.density)
        missing = [i for i in ids if i not in facts]
        if missing:
            raise CaseError(
                str(deck), f"FLUTTER {fl.sid}", f"names FLFACT {missing[0]}, which the deck does not define"
            )
        if any(np.isclose(facts[fl.mach].factors, mach)):
            V = max(V or 0.0, float(np.max(np.abs(facts[fl.reduced_freq_velocity].factors))))
            rho = float(model.aero.rho_ref) * float(facts[fl.density].factors[0])
    if velocity is not None:
        V = float(velocity)
    if V is None:
        raise CaseError(
            str(deck), "FLUTTER", f"no FLUTTER card at Mach {mach:g} gives a reference speed; give one with --velocity"
        )
    q_max = 0.5 * rho * (1.5 * V) ** 2
    return Case(
        name=name or f"{deck.stem} (NASTRAN SOL 145, Mach {mach:g}{note})",
        units=units,
        b=b,
        V=V,
        Ms=np.diag(mass),
        Ks=np.diag(stiff),
        Bs=np.zeros((n, n)) if Bs is None else Bs,
        Mc=np.zeros((n, 0)),
        k=k,
        Qs=Qs,
        Qc=np.zeros((k.size, n, 0), complex),
        modes=[f"mode {i + 1} ({w / (2 * np.pi):.4g} Hz)" for i, w in enumerate(omega)],
        rfa={"method": "minimum-state", "n_lags": 4},
        q_max=q_max,
        density=rho,
        has_Bs=Bs is not None,
    )
