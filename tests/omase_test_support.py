"""Constants and helpers shared by the tests (a uniquely named module, not a package)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases" / "typical_section"

# docs/benchmarks.md section 1 (HP-1) and section 2 (Karpel's 3-DOF section), exact Theodorsen.
HP1_SPEED_RATIO, HP1_FREQ_RATIO = 2.1839, 0.6490
KARPEL_U_F, KARPEL_W_F = 301.67, 70.57


def model_of_case(case):
    """ASE model of a case with a fresh fit of its aerodynamics."""
    from omase.rfa import fit_case
    from omase.statespace import ASEModel

    return ASEModel.from_case(case, fit_case(case))


def load_script(path: Path, name: str):
    """Import a case script (cases/ are scripts, not packages) under a unique module name."""
    import importlib.util
    import sys

    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
