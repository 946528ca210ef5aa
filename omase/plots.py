"""Pictures an engineer reads: root loci over q, damping/frequency versus q, RFA fit quality."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .outputs import save_png  # noqa: E402
from .structure.beam import interpolate


def _save(fig, path: str | os.PathLike) -> Path:
    path = save_png(fig, path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


NEAR_REAL = 0.02  # |Im| below this fraction of |lambda|: a (nearly) real root, whose g = 2 Re/|Im| is not a damping


def _oscillatory_branches(lam: np.ndarray) -> np.ndarray:
    """Structural roots: in the upper half-plane for most of the sweep (one of each conjugate pair)
    and lightly damped where the sweep starts (aerodynamic lag and flight-mechanics roots are not)."""
    scale = max(np.max(np.abs(lam)), 1e-300)
    upper = np.mean(lam.imag > 1e-6 * scale, axis=0) > 0.5
    zeta0 = -lam[0].real / np.maximum(np.abs(lam[0]), 1e-300)
    return np.flatnonzero(upper & (zeta0 < 0.3))


def _pair_traces(lam: np.ndarray, r: int) -> list[np.ndarray]:
    """The locus of branch ``r`` and its conjugate partner as curves that do not depend on which of two roots the
    tracking called which: the upper root while the pair is complex, then, where it has split into two real
    roots, the right one on the same curve and the left one on a second (NaN elsewhere). At a split the two
    branches are interchangeable, and round-off (another CPU or BLAS) decides which one tracking follows."""
    scale = max(np.max(np.abs(lam)), 1e-300)
    d = np.abs(lam[0] - np.conj(lam[0, r]))
    d[r] = np.inf
    p = int(np.argmin(d))
    if d[p] > 1e-6 * scale:  # no conjugate partner (a complex family): the branch as tracked
        return [lam[:, r]]
    a, b = lam[:, r], lam[:, p]
    real = (np.abs(a.imag) <= 1e-9 * scale) & (np.abs(b.imag) <= 1e-9 * scale)
    upper = np.where(a.imag >= b.imag, a, b)
    right = np.where(a.real >= b.real, a, b).real
    left = np.where(a.real >= b.real, b, a).real
    main = np.where(real, right + 0j, upper)
    second = np.where(real, left + 0j, np.nan + 0j)
    return [main, second] if real.any() else [main]


def root_locus(
    result, path: str | os.PathLike, title: str = "", q_unit: str = "Pa", max_omega: float | None = None
) -> Path:
    """Closed-loop root loci over q (the paper's Fig. 2), flutter point marked."""
    sw = result.sweep
    lam = sw.lam
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    branches = _oscillatory_branches(lam)
    norm = plt.Normalize(sw.t[0], sw.t[-1])
    cmap = plt.get_cmap("viridis")
    for r in branches:
        for z in _pair_traces(lam, r):
            ok = ~np.isnan(z.real)
            ax.plot(z.real[ok], z.imag[ok], color="0.75", lw=0.8, zorder=1)
            sc = ax.scatter(z.real[ok], z.imag[ok], c=sw.t[ok], cmap=cmap, norm=norm, s=8, zorder=2)
        ax.annotate(f"{r}", (lam[0, r].real, lam[0, r].imag), fontsize=7, color="0.4")
    if branches.size:
        fig.colorbar(sc, ax=ax, label=f"q [{q_unit}]")
    if result.critical is not None:
        c = result.critical
        ax.plot(
            [0],
            [abs(c.lam.imag)],
            marker="*",
            ms=14,
            color="crimson",
            zorder=3,
            label=f"flutter q_f = {result.q_f:.5g} {q_unit}, omega_f = {result.omega_f:.4g} rad/s",
        )
        ax.legend(loc="upper left", fontsize=8)
    ax.axvline(0.0, color="k", lw=0.8)
    if branches.size:
        im = lam[:, branches]
        top = max_omega or 1.15 * np.max(im.imag)
        keep = im.imag <= top
        lo = np.percentile(im.real[keep], 2) if keep.any() else -1.0
        hi = max(np.max(im.real[keep]), 0.0) if keep.any() else 1.0
        pad = 0.1 * (hi - lo + 1e-12)
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_ylim(0, top)
    ax.set_xlabel("Re(lambda) [1/s]")
    ax.set_ylabel("Im(lambda) [rad/s]")
    ax.set_title(title or "Closed-loop root loci over q", wrap=True)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def damping_frequency(
    result,
    path: str | os.PathLike,
    title: str = "",
    q_unit: str = "Pa",
    v_unit: str = "m/s",
    rho_unit: str = "kg/m^3",
) -> Path:
    """Damping ``g = 2 Re(lambda)/|Im(lambda)|`` (positive: unstable, as on a p-k V-g plot) and frequency of every
    oscillatory root versus q, or versus V for a matched-point sweep at a density (the V-g / V-f plot)."""
    sw = result.sweep
    lam = sw.lam
    branches = _oscillatory_branches(lam)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    matched = result.density is not None  # a matched-point sweep runs over V, not q
    x_flutter = result.V_f if matched else result.q_f
    gs = []
    hidden = 0
    for r in branches:
        l = lam[:, r]
        # g = 2 Re/|Im| means nothing for a root near the real axis (a rigid-body root at 1e-4 rad/s gave g = 2e12 and
        # an axis on which no elastic crossing could be seen): those stretches are left out of the damping panel.
        oscillatory = np.abs(l.imag) >= NEAR_REAL * np.abs(l)
        if not oscillatory.any():
            hidden += 1
            continue
        g = np.where(oscillatory, 2.0 * l.real / np.maximum(np.abs(l.imag), 1e-300), np.nan)
        gs.append(g)
        a1.plot(sw.t, g, lw=1.2, label=f"{abs(l[0].imag):.4g} rad/s at start")
        a2.plot(sw.t, np.abs(l.imag), lw=1.2)
    a1.axhline(0.0, color="k", lw=0.8)
    if x_flutter is not None:
        for a in (a1, a2):
            a.axvline(x_flutter, color="crimson", ls="--", lw=1)
    a1.set_ylabel("damping g = 2 Re/|Im| (> 0 unstable)")
    if gs:
        hi = np.nanpercentile(np.array(gs), 99)
        a1.set_ylim(max(np.nanmin(np.array(gs)), -1.0), max(hi, 0.05) * 1.1 + 0.02)
    if hidden or any(np.isnan(g).any() for g in gs):
        a1.text(
            0.99,
            0.97,
            f"not shown: roots within {NEAR_REAL:g} |lambda| of the real axis (rigid-body, divergence)",
            transform=a1.transAxes,
            fontsize=7,
            color="0.4",
            ha="right",
            va="top",
        )
    a2.set_ylabel("frequency [rad/s]")
    a2.set_xlabel(f"V [{v_unit}] at density {result.density:g} {rho_unit}" if matched else f"q [{q_unit}]")
    a1.legend(fontsize=7, ncol=3)
    a1.set_title(title or "Damping and frequency versus q", wrap=True)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def rfa_fit(
    k: np.ndarray,
    Q: np.ndarray,
    rfa,
    path: str | os.PathLike,
    names: list[str] | None = None,
    max_terms: int = 4,
    critical_k: list[float] | None = None,
) -> Path:
    """Tabulated (markers) versus fitted (lines) real and imaginary parts of each term, on a k axis that is
    linear near 0 and logarithmic above the first tabulated k (so the low-k fit shows); dotted lines mark the
    critical reduced frequencies of the automatic fit."""
    n, m = Q.shape[1], Q.shape[2]
    rows, cols = min(n, max_terms), min(m, max_terms)
    k1 = k[1] if k.size > 1 and k[1] > 0 else 1e-3
    kk = np.unique(np.r_[np.linspace(0.0, k1, 20), np.geomspace(k1, k[-1], 300)])
    Qf = rfa.evaluate(kk)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.7 * rows), squeeze=False)
    names = names or [str(i) for i in range(m)]
    for i in range(rows):
        for j in range(cols):
            ax = axes[i, j]
            ax.plot(k, Q[:, i, j].real, "o", ms=3, color="C0")
            ax.plot(k, Q[:, i, j].imag, "s", ms=3, color="C1")
            ax.plot(kk, Qf[:, i, j].real, "-", lw=1, color="C0", label="Re")
            ax.plot(kk, Qf[:, i, j].imag, "-", lw=1, color="C1", label="Im")
            for kc in critical_k or []:
                ax.axvline(kc, color="crimson", ls=":", lw=0.8)
            ax.set_xscale("symlog", linthresh=k1, linscale=0.5)
            ax.set_xlim(0.0, kk[-1] * 1.05)  # k >= 0: autoscaling gave a quarter of each panel to negative k
            ax.set_title(f"Q[{names[i] if i < len(names) else i}, {names[j]}]  err {rfa.error[i, j]:.2%}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if i == rows - 1:
                ax.set_xlabel("k (linear below the first tabulated k, log above)", fontsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        f"{rfa.method} fit, {rfa.lags.size} lags ({rfa.n_states} aerodynamic states): markers tabulated, lines fitted"
        + ("; dotted: critical k" if critical_k else ""),
        fontsize=9,
        wrap=True,
    )
    fig.tight_layout()
    return _save(fig, path)


def beam_mode_shapes(beam, modes, path: str | os.PathLike, title: str = "", n_show: int = 4) -> Path:
    """Bending deflection and twist of the first modes along the span."""
    ys = np.linspace(beam.y[0], beam.y[-1], 200)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    n = min(n_show, modes.phi.shape[1])
    for j in range(n):
        vals = [interpolate(beam, modes.phi[:, [j]], y) for y in ys]
        a1.plot(ys, [v["z"][0] for v in vals], label=f"mode {j + 1}: {modes.omega[j]:.4g} rad/s")
        a2.plot(ys, [v["twist"][0] for v in vals])
    a1.set_xlabel("span y")
    a1.set_ylabel("bending deflection w (mass-normalised)")
    a2.set_xlabel("span y")
    a2.set_ylabel("twist phi [rad] (mass-normalised)")
    a1.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle(title or "Mode shapes", wrap=True)
    fig.tight_layout()
    return _save(fig, path)
