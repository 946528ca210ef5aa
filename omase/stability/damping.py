"""Smooth stability constraints: KS aggregates of root damping over a grid of dynamic pressures (flutter and
divergence) and over perturbed loop gains at q_d (margins, :func:`margin_damping_ks`).

An alternative to the lowest instability q_inst (Eq. 10) as a design constraint. Instead of finding the lowest
crossing, every root's damping indicator ``sigma = Re(lambda)/sqrt(|lambda|^2 + omega_ref^2)`` (minus the
damping ratio for ``|lambda| >> omega_ref``, ``Re(lambda)/omega_ref`` for a slow real root) is evaluated at fixed
points ``q_k = q_d (1 + FM_req) k / n_q`` and the Kreisselmeier-Steinhauser function

    KS = sigma_max + ln( sum_jk exp(rho (sigma_jk - sigma_max)) ) / rho

bounds their maximum from above. ``KS <= -zeta_req`` asks every root to keep at least the damping
ratio ``zeta_req`` up to ``q_d (1 + FM_req)``. Every root counts, as in Eq. 10: oscillatory ones (flutter) and
real ones (divergence, a roll-subsidence root destabilised by feedback through a reversing surface); only the
neutral roots at the origin (rigid-body integrators) are left out. No root finding and no mode tracking: the
value and its gradient are smooth through a change of mechanism, where q_inst has a kink. The gradient comes
from the same eigen-solutions (Eq. 15 for every root that carries weight). Like any grid method it can miss a
hump mode that is unstable only between two grid points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import eigh

from ..statespace import PENCIL_ARRAYS, Pencil, pencil_eigen_derivatives
from .eigen import at_origin, eig_lr

RHO = 1000.0  # KS sharpness: overestimates the max by at most ln(n_roots n_q)/rho (0.006 for 400 roots)
N_Q = 24


@dataclass
class DampingKS:
    """KS damping over the grid ``q`` (n_q,); ``sigma`` (n_q, N) per root (NaN: excluded: neutral
    roots at the origin and lower-half-plane conjugates); ``derivatives`` of ``value`` with respect
    to the pencil arrays, ``G`` and ``q_design`` (empty when not asked for)."""

    value: float
    sigma_max: float
    q: np.ndarray
    sigma: np.ndarray
    lam: np.ndarray
    derivatives: dict[str, np.ndarray | float] = field(default_factory=dict)
    omega_ref: float = 1.0

    @property
    def critical(self) -> tuple[float, complex]:
        """The grid point and root of the largest sigma."""
        k, j = np.unravel_index(np.nanargmax(self.sigma), self.sigma.shape)
        return float(self.q[k]), complex(self.lam[k, j])


def damping_ks(
    pencil: Pencil,
    q_design: float,
    G: np.ndarray,
    fm_req: float = 0.44,
    rho: float = RHO,
    n_q: int = N_Q,
    derivatives: bool = True,
    omega_ref: float = 1.0,
) -> DampingKS:
    """KS of ``sigma = Re(lambda)/sqrt(|lambda|^2 + omega_ref^2)`` (:func:`damping_indicator`) over every
    closed-loop root at ``q_k``, k = 1..n_q: oscillatory and real, elastic and rigid-body branches (the neutral
    roots at the origin, ``|lambda| < 1e-8`` of the largest, and the lower-half-plane conjugates left out).

    The grid ends at ``q_d (1 + fm_req)``, the dynamic pressure the flutter-margin requirement
    (Eq. 10) protects, and moves with ``q_design``. Derivatives: ``dsigma = Re(c dlambda)`` with
    ``c = 1/r - Re(lambda) conj(lambda)/r^3``, ``r^2 = |lambda|^2 + omega_ref^2``, and ``dlambda`` from Eq. 15
    with the left and right eigenvectors of that root; ``dq_k/dq_d = (1 + fm_req) k/n_q``.
    """
    G = np.asarray(G, float)
    s = np.arange(1, n_q + 1) / n_q
    q = q_design * (1.0 + fm_req) * s
    N = pencil.E0.shape[0]
    sigma = np.full((n_q, N), np.nan)
    lams = np.zeros((n_q, N), complex)
    vecs = []
    for k, qk in enumerate(q):
        lam, X, Y = eig_lr(*pencil.closed(qk, G))
        # Every root of the upper half-plane or the real axis (a real pencil gives exact conjugates), real
        # roots included (divergence, the roll-subsidence root through a reversing surface): Eq. 10.
        keep = (lam.imag >= 0) & ~at_origin(lam)
        sigma[k, keep] = lam[keep].real / np.sqrt(np.abs(lam[keep]) ** 2 + omega_ref**2)
        lams[k] = lam
        vecs.append((X, Y))
    value, smax, w = _ks(sigma, rho)
    out = DampingKS(value, smax, q, sigma, lams, omega_ref=omega_ref)
    if derivatives:
        points = [(q[k], G, (1.0 + fm_req, s[k])) for k in range(n_q)]  # dq_k/dq_d = (1 + fm_req) k/n_q
        out.derivatives = _ks_derivatives(pencil, G.shape, points, lams, vecs, w, omega_ref)
    return out


def _ks(sigma: np.ndarray, rho: float) -> tuple[float, float, np.ndarray]:
    """``(KS, sigma_max, dKS/dsigma)`` of the indicators ``sigma`` (NaN: left out)."""
    smax = float(np.nanmax(sigma))
    e = np.where(np.isnan(sigma), 0.0, np.exp(rho * (np.nan_to_num(sigma, nan=-np.inf) - smax)))
    total = e.sum()
    return float(smax + np.log(total) / rho), smax, e / total


def _ks_derivatives(pencil: Pencil, G_shape: tuple, points: list, lams, vecs, w, omega_ref: float, adjust=None):
    """The derivatives of a KS damping with respect to the pencil arrays, ``G`` and ``q_design``: Eq. 15 for every
    root that carries weight (``w > 1e-12``), at its point ``(q, G, factors of dq/dq_design)``; ``adjust(k, dG)``: the
    chain rule from the point's gains to the design's (a perturbed loop)."""
    acc: dict[str, np.ndarray | float] = {n: 0.0 for n in (*PENCIL_ARRAYS, "G")}
    acc["q_design"] = 0.0
    for k, j in zip(*np.nonzero(w > 1e-12)):
        q_k, G_k, dq = points[k]
        lam = lams[k, j]
        c = damping_indicator(lam, omega_ref)[1]
        X, Y = vecs[k]
        d = pencil_eigen_derivatives(pencil, q_k, G_k, lam, X[:, j], Y[:, j])
        if adjust is not None:
            d["G"] = adjust(k, d["G"])
        for n in (*PENCIL_ARRAYS, "G"):
            acc[n] = acc[n] + w[k, j] * np.real(c * d[n])
        term = w[k, j] * float(np.real(c * d["q"]))
        for f in dq:  # the chain factors one by one, in the order the formula reads
            term = term * f
        acc["q_design"] += term
    shapes = {"E0": pencil.E0.shape, "F0": pencil.F0.shape, "B": pencil.B.shape, "Cv": pencil.Cv.shape}
    shapes |= {"Ca": pencil.Ca.shape, "G": G_shape}
    return {n: (np.zeros(shapes[n]) + acc[n]) for n in shapes} | {"q_design": float(acc["q_design"])}


def lowest_elastic_frequency(Ms: np.ndarray, Ks: np.ndarray) -> float | None:
    """The lowest nonzero in-vacuo frequency [rad/s] (the first elastic mode), None when every mode is rigid."""
    w = np.sqrt(np.clip(eigh(Ks, Ms, eigvals_only=True), 0.0, None))
    w = w[w > 1e-6 * max(float(w.max()), 1e-300)]
    return float(w.min()) if w.size else None


def reference_frequency(Ms: np.ndarray, Ks: np.ndarray) -> float:
    """A tenth of the lowest nonzero in-vacuo frequency [rad/s] (1 rad/s when every mode is rigid): the default
    ``omega_ref`` of :func:`margin_damping_ks`, below which a real root's indicator is ``Re(lambda)/omega_ref``."""
    w = lowest_elastic_frequency(Ms, Ks)
    return 1.0 if w is None else 0.1 * w


def damping_indicator(lam: complex, omega_ref: float) -> tuple[float, complex]:
    """``sigma = Re(lambda)/sqrt(|lambda|^2 + omega_ref^2)`` of one root (the damping ratio for ``|lambda| >>
    omega_ref``, ``Re(lambda)/omega_ref`` for a slow real root) and ``c`` with ``dsigma = Re(c dlambda)``."""
    r2 = abs(lam) ** 2 + omega_ref**2
    return float(lam.real / np.sqrt(r2)), 1.0 / np.sqrt(r2) - lam.real * np.conj(lam) / r2**1.5


GM_REQ, PM_REQ = 6.0, 45.0  # the margin requirements (dB, deg) the perturbed loops cover by default
N_STEPS = 3  # perturbations per direction: t_req k / N_STEPS, k = 1..N_STEPS


@dataclass
class MarginDampingKS:
    """KS damping of the closed loop at ``q_design`` over every perturbed loop gain.

    ``factors`` (n_p,) are the complex factors applied to ``G_ij`` of ``loops[pert[p]]`` (``pert[p] = -1``: the
    nominal loop); ``sigma`` (n_p, N) the damping indicator per root (NaN: neutral roots at the origin);
    ``derivatives`` of ``value`` with respect to the pencil arrays, ``G`` and ``q_design``."""

    value: float
    sigma_max: float
    factors: np.ndarray
    pert: np.ndarray
    sigma: np.ndarray
    lam: np.ndarray
    derivatives: dict[str, np.ndarray | float] = field(default_factory=dict)

    @property
    def critical(self) -> tuple[int, complex, complex]:
        """``(loop index or -1, factor, root)`` of the largest sigma."""
        p, j = np.unravel_index(np.nanargmax(self.sigma), self.sigma.shape)
        return int(self.pert[p]), complex(self.factors[p]), complex(self.lam[p, j])


def loop_perturbations(n_loops: int, gm_req: float, pm_req: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The gain factors of :func:`margin_damping_ks`: the nominal loop (factor 1), then per loop ``kappa^(k/n)``,
    ``kappa^(-k/n)`` with ``kappa = 10^(gm_req/20)`` and ``e^(+-i theta k/n)`` with ``theta = pm_req`` (Eq. 11-12),
    k = 1..n. Returns ``(factors, loop index per factor)``."""
    s = np.arange(1, n_steps + 1) / n_steps
    t_g, t_p = gm_req / (20.0 / np.log(10.0)), np.deg2rad(pm_req)
    one = np.concatenate([np.exp(t_g * s), np.exp(-t_g * s), np.exp(1j * t_p * s), np.exp(-1j * t_p * s)])
    factors = np.concatenate([[1.0 + 0j], np.tile(one, n_loops)])
    pert = np.concatenate([[-1], np.repeat(np.arange(n_loops), one.size)])
    return factors, pert


def margin_damping_ks(
    pencil: Pencil,
    q_design: float,
    G: np.ndarray,
    loops: list[tuple[int, int]],
    gm_req: float = GM_REQ,
    pm_req: float = PM_REQ,
    omega_ref: float = 1.0,
    rho: float = RHO,
    n_steps: int = N_STEPS,
    derivatives: bool = True,
) -> MarginDampingKS:
    """KS of the damping indicator over the closed loop at ``q_design`` with each loop's gain scaled and rotated
    through the margin requirements: a smooth constraint for "GM >= gm_req and PM >= pm_req in every loop".

    For every loop ``(i, j)`` the gain ``G_ij`` is multiplied by each factor of :func:`loop_perturbations`
    (gain within ``+-gm_req`` dB, phase within ``+-pm_req`` deg, the other gains closed as in Eq. 11-12) and
    every root's ``sigma = Re(lambda) / sqrt(|lambda|^2 + omega_ref^2)`` enters the Kreisselmeier-Steinhauser
    function ``KS = sigma_max + ln(sum exp(rho (sigma - sigma_max))) / rho``. ``KS < 0`` means every perturbed
    loop is stable at the grid points; ``KS <= -zeta_req`` asks for damping ratio ``zeta_req`` as well. Real
    roots count (a loop can diverge through the origin); ``omega_ref`` [rad/s] keeps sigma smooth there
    (sigma ~ Re(lambda)/omega_ref for ``|lambda| << omega_ref``, the damping ratio for ``|lambda| >> omega_ref``).
    Neutral roots at the origin (rigid-body integrators, ``|lambda| < 1e-8`` of the largest) are left out.

    Unlike the margins themselves the value and its gradient exist and are continuous at every design, also
    where a margin appears, vanishes or changes mechanism, and at unstable designs (KS > 0 measures how far).
    Like any grid it can miss an instability that exists only between two perturbation points.

    Derivatives: ``dsigma = Re(c dlambda)`` with ``c = 1/r - Re(lambda) conj(lambda)/r^3``, ``r^2 = |lambda|^2 +
    omega_ref^2``, and ``dlambda`` from Eq. 15 at the perturbed gains; ``dlambda/dG_ij = f dlambda/dG*_ij`` for the
    perturbed entry (factor ``f``).
    """
    G = np.asarray(G, float)
    factors, pert = loop_perturbations(len(loops), gm_req, pm_req, n_steps)
    N = pencil.E0.shape[0]
    sigma = np.full((factors.size, N), np.nan)
    lams = np.zeros((factors.size, N), complex)
    vecs, gains = [], []
    for p, (f, ell) in enumerate(zip(factors, pert)):
        Gp = G.astype(complex)
        if ell >= 0:
            i, j = loops[ell]
            Gp[i, j] *= f
        lam, X, Y = eig_lr(*pencil.closed(q_design, Gp if ell >= 0 and f.imag != 0 else Gp.real))
        keep = ~at_origin(lam)
        sigma[p, keep] = lam[keep].real / np.sqrt(np.abs(lam[keep]) ** 2 + omega_ref**2)
        lams[p] = lam
        vecs.append((X, Y))
        gains.append(Gp)
    value, smax, w = _ks(sigma, rho)
    out = MarginDampingKS(value, smax, factors, pert, sigma, lams)
    if derivatives:

        def adjust(p: int, dG) -> np.ndarray:
            dG = np.array(dG, complex)
            if pert[p] >= 0:
                i, k = loops[pert[p]]
                dG[i, k] *= factors[p]  # G*_ij = f G_ij
            return dG

        points = [(q_design, Gp, ()) for Gp in gains]
        out.derivatives = _ks_derivatives(pencil, G.shape, points, lams, vecs, w, omega_ref, adjust)
    return out
