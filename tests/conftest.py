"""Shared fixtures. Tests set OPENMDAO_REPORTS=0; every input they read is in the repository."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("OPENMDAO_REPORTS", "0")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # omase_test_support
from omase_test_support import CASES, load_script, model_of_case  # noqa: E402


@pytest.fixture(scope="session")
def generator():
    return load_script(CASES / "generate.py", "typical_section_generate")


@pytest.fixture(scope="session")
def ase_case(generator):
    return generator.ase()


@pytest.fixture(scope="session")
def ase_model(ase_case):
    return model_of_case(ase_case)


@pytest.fixture(scope="session")
def ase_model_two_sensors(ase_model):
    """The ASE section with a second (plunge-rate) loop closed, so cross-gain terms are exercised."""
    from omase.case import Sensor

    return ase_model.with_(
        sensors=ase_model.sensors + [Sensor("plunge_rate", "rate", np.array([1.0, 0.0]))],
        G=np.array([[0.03, 0.01]]),
    )


@pytest.fixture(scope="session")
def ase_exact(generator, ase_case):
    """Frequency-domain reference system of the ASE section with exact Theodorsen Q(ik)."""
    from omase.aero.theodorsen import section_gaf
    from omase.stability.frequency_domain import GAF, FDSystem

    p = generator.KARPEL
    c = ase_case

    def Q(k):
        return section_gaf([k], p["b"], p["a"], p["c"])[0][:2, :]

    # Theodorsen's Q is known for every k; the range searched is k <= 5 (omega <= 1500 rad/s at V = 300 m/s).
    return FDSystem(c.Ms, c.Ks, c.Bs, c.Mc, GAF(fun=Q, k_max=5.0), c.b, c.V, c.actuators, [0], c.sensors, c.G)
