"""The ``omase`` OpenMDAO report: root loci and a margins table at the final point of each run."""

from __future__ import annotations

from pathlib import Path

from openmdao.utils.reports_system import register_report

from ..case import write_atomic_text
from .flutter import FlutterComp
from .margins import KEYS, MarginsComp


def _components(system, kind):
    return [s for s in system.system_iter(recurse=True, typ=kind)]


def ase_report(prob) -> None:
    """Write ``omase_ase.md`` and one root-locus PNG per flutter component into the reports folder."""
    from ..plots import root_locus

    out = Path(prob.get_reports_dir())
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# omase: ASE state at the final point", ""]
    for comp in _components(prob.model, FlutterComp):
        res = comp.result
        if res is None:
            continue
        qu = comp.options["q_units"] or ""
        name = comp.pathname.replace(".", "_")
        png = root_locus(res, out / f"{name}_rootlocus.png", title=f"{comp.pathname}: root loci", q_unit=qu)
        qf = "none below q_max" if res.q_f is None else f"{res.q_f:.6g} {qu} at {res.omega_f:.5g} rad/s"
        qi = "none below q_max" if res.q_inst is None else f"{res.q_inst:.6g} {qu} ({res.kind})"
        lines += [
            f"## {comp.pathname}",
            "",
            f"q_f = {qf}; lowest instability: {qi}",
            "",
            f"![root loci]({png.name})",
            "",
        ]
    for comp in _components(prob.model, MarginsComp):
        res = comp.result
        if res is None:
            continue
        lines += [
            f"## {comp.pathname}: margins at q_d = {res.q_design:g}",
            "",
            "| loop | gain | GM+ [dB] | GM- [dB] | PM+ [deg] | PM- [deg] |",
            "|---|---|---|---|---|---|",
        ]
        for lp in res.loops:
            cells = ["-" if getattr(lp, k).value is None else f"{getattr(lp, k).value:.3f}" for k, _, _ in KEYS]
            lines.append(f"| {lp.actuator} <- {lp.sensor} | {lp.gain:.5g} | " + " | ".join(cells) + " |")
        if not res.stable:
            lines.append("\nThe nominal loop is unstable at q_d: no margins.")
        lines.append("")
    write_atomic_text(out / "omase_ase.md", "\n".join(lines))


def omase_ase() -> None:
    """Entry point of group ``openmdao_report``: registers the report for every Problem's run_driver."""
    register_report(
        "omase_ase", ase_report, "omase ASE root loci and margins at the final point", "Problem", "run_driver", "post"
    )
