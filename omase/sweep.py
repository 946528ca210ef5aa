"""Flutter clearance and margins over many conditions, through one pluggable executor.

A sweep spec (YAML, ``format: omase-sweep/1``) lists case files (one per Mach number or mass case: each
carries its own aerodynamics and structure), design dynamic pressures and gain sets; every combination is
one task. A task loads its case in the worker (one model per worker process, cached there; nothing set
up is ever pickled), runs flutter and margins and returns one table row. Executors: ``serial``,
``process`` (a process pool, one BLAS thread per worker) and ``dask`` (``dask.distributed``: a
``LocalCluster`` or any scheduler address). Results go to one CSV or Parquet table and a clearance plot.

    format: omase-sweep/1
    cases: [cases/goland/goland.yaml]        # relative to the spec file
    q_design: [1000.0, 2000.0]               # optional (default: each case's own)
    gains: {nominal: null, doubled: {scale: 2.0}, off: {scale: 0.0}}   # optional; or {G: [[...]]}
    requirements: {FM: 0.44, GM: 6.0, PM: 60.0}                        # optional (the paper's)
    executor: {kind: process, workers: 2}    # serial | process | dask (+ scheduler: tcp://host:8786)
    output: sweep.csv                        # .csv or .parquet, relative to the spec file
    plot: sweep.png                          # optional clearance plot
"""

from __future__ import annotations

import csv
import io
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .analysis import REQUIREMENTS
from .errors import CaseError

FORMAT = "omase-sweep/1"
EXECUTORS = ("serial", "process", "dask")
COLUMNS = [
    "case",
    "case_name",
    "q_design",
    "gains",
    "q_f",
    "omega_f",
    "FM",
    "gm_min_db",
    "pm_min_deg",
    "stable_at_q_design",
    "cleared",
    "seconds",
    "error",
]


@dataclass
class Task:
    """One condition: a case file, a design dynamic pressure (None: the case's), a named gain set."""

    case: str
    q_design: float | None
    gains: str
    gain_rule: dict | None  # None: the case's gains; {"scale": s} or {"G": [[...]]}
    requirements: dict


@dataclass
class SweepSpec:
    file: str
    tasks: list[Task]
    executor: str = "serial"
    workers: int = 1
    scheduler: str | None = None
    output: Path | None = None
    plot: Path | None = None
    requirements: dict = field(default_factory=lambda: dict(REQUIREMENTS))


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep spec; every error names the file and the field (CaseError, exit 2)."""
    from .case import read_yaml

    path = Path(path)
    file = str(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise CaseError(file, "", "must be a mapping")
    if data.get("format") != FORMAT:
        raise CaseError(file, "format", f"must be {FORMAT!r}, got {data.get('format')!r}")
    base = path.parent
    cases = data.get("cases")
    if not isinstance(cases, list) or not cases or not all(isinstance(c, str) for c in cases):
        raise CaseError(file, "cases", "must be a non-empty list of case files")
    case_paths = []
    for i, c in enumerate(cases):
        p = (base / c).resolve()
        if not p.is_file():
            raise CaseError(file, f"cases[{i}]", f"case file {c!r} not found")
        case_paths.append(str(p))
    qd = data.get("q_design", [None])
    if not isinstance(qd, list) or not qd:
        raise CaseError(file, "q_design", "must be a non-empty list of dynamic pressures")
    for i, q in enumerate(qd):
        if q is not None and (not isinstance(q, (int, float)) or not q > 0 or q == float("inf")):
            raise CaseError(file, f"q_design[{i}]", f"must be positive and finite, got {q!r}")
    gains = data.get("gains", {"case": None})
    if not isinstance(gains, dict) or not gains:
        raise CaseError(file, "gains", "must be a mapping of gain-set names to null, {scale: s} or {G: matrix}")
    for name, rule in gains.items():
        if rule is None:
            continue
        if not isinstance(rule, dict) or len(rule) != 1 or next(iter(rule)) not in ("scale", "G"):
            raise CaseError(file, f"gains.{name}", "must be null, {scale: s} or {G: matrix}")
        if "scale" in rule and not isinstance(rule["scale"], (int, float)):
            raise CaseError(file, f"gains.{name}.scale", f"must be a number, got {rule['scale']!r}")
        if "G" in rule:
            try:
                np.asarray(rule["G"], float)
            except (TypeError, ValueError):
                raise CaseError(file, f"gains.{name}.G", "must be a matrix of numbers") from None
    req = REQUIREMENTS | dict(data.get("requirements") or {})
    for k, v in req.items():
        if k not in ("FM", "GM", "PM") or not isinstance(v, (int, float)):
            raise CaseError(file, f"requirements.{k}", "known requirements FM, GM [dB], PM [deg], numbers")
    ex = data.get("executor", {"kind": "serial"})
    if isinstance(ex, str):
        ex = {"kind": ex}
    kind = ex.get("kind", "serial")
    if kind not in EXECUTORS:
        raise CaseError(file, "executor.kind", f"must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    workers = ex.get("workers", os.cpu_count() or 1)
    if not isinstance(workers, int) or workers < 1:
        raise CaseError(file, "executor.workers", f"must be a positive integer, got {workers!r}")
    out = data.get("output")
    if out is not None and not str(out).endswith((".csv", ".parquet")):
        raise CaseError(file, "output", f"must end in .csv or .parquet, got {out!r}")
    tasks = [
        Task(c, None if q is None else float(q), str(g), rule, req)
        for c in case_paths
        for q in qd
        for g, rule in gains.items()
    ]
    return SweepSpec(
        file=file,
        tasks=tasks,
        executor=kind,
        workers=workers,
        scheduler=ex.get("scheduler"),
        output=None if out is None else (base / out).resolve(),
        plot=None if data.get("plot") is None else (base / data["plot"]).resolve(),
        requirements=req,
    )


@lru_cache(maxsize=8)
def _model(case_path: str):
    """The case and its model, once per worker process (the stored fit, or a fit made here)."""
    from .analysis import model_of
    from .case import load_case

    case = load_case(case_path)
    return case, model_of(case, warn=lambda _msg: None)


def run_task(task: Task) -> dict:
    """Flutter and margins of one condition -> one row (errors are reported in the row, not raised)."""
    from .stability.flutter import flutter
    from .stability.margins import margins

    t0 = time.perf_counter()
    row = dict.fromkeys(COLUMNS, None)
    row |= {"case": task.case, "q_design": task.q_design, "gains": task.gains, "error": ""}
    try:
        case, model = _model(task.case)
        row["case_name"] = case.name
        q_d = task.q_design if task.q_design is not None else case.q_design
        if q_d is None or case.q_max is None:
            raise CaseError(task.case, "analysis.q_design" if q_d is None else "analysis.q_max", "missing")
        row["q_design"] = q_d
        G = np.array(model.G, float)
        if task.gain_rule is not None:
            if "scale" in task.gain_rule:
                G = G * float(task.gain_rule["scale"])
            else:
                G = np.asarray(task.gain_rule["G"], float).reshape(G.shape)
        f = flutter(model, case.q_max, G=G)
        q_f = 0.0 if f.unstable_at_start else (f.q_f if f.q_f is not None else float(case.q_max))
        row |= {"q_f": q_f, "omega_f": f.omega_f, "FM": (q_f - q_d) / q_d}
        gm, pm, stable = np.inf, np.inf, True
        if G.any():
            mr = margins(model, q_d, G=G)
            stable = mr.stable
            for lp in mr.loops:
                for key in ("gm_pos", "gm_neg"):
                    v = getattr(lp, key).value
                    gm = min(gm, abs(v)) if v is not None else gm
                for key in ("pm_pos", "pm_neg"):
                    v = getattr(lp, key).value
                    pm = min(pm, abs(v)) if v is not None else pm
            if not stable:
                gm = pm = 0.0
        r = task.requirements
        row |= {
            "gm_min_db": None if gm == np.inf else gm,
            "pm_min_deg": None if pm == np.inf else pm,
            "stable_at_q_design": bool(stable),
            "cleared": bool(row["FM"] >= r["FM"] and stable and gm >= r["GM"] and pm >= r["PM"]),
        }
    except Exception as exc:  # one bad condition must not lose the others
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["seconds"] = time.perf_counter() - t0
    return row


def _limit_threads() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def execute(
    fn: Callable,
    tasks: list,
    kind: str = "serial",
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list:
    """``[fn(t) for t in tasks]`` on the chosen executor, results in task order."""
    n = len(tasks)
    if kind == "serial":
        out = []
        for i, t in enumerate(tasks, 1):
            out.append(fn(t))
            if progress:
                progress(i, n)
        return out
    if kind == "process":
        import multiprocessing

        ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_limit_threads) as pool:
            futs = [pool.submit(fn, t) for t in tasks]
            for i, f in enumerate(futs, 1):
                f.result()
                if progress:
                    progress(i, n)
            return [f.result() for f in futs]
    if kind == "dask":
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError:
            raise CaseError("executor", "kind", "dask needs dask.distributed (pip install 'omase[dask]')") from None
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(scheduler or cluster)
        try:
            futs = client.map(fn, tasks, pure=False)
            for i, _ in enumerate(as_completed(futs), 1):
                if progress:
                    progress(i, n)
            return client.gather(futs)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    raise ValueError(f"unknown executor {kind!r}")


def _rel(path: str) -> str:
    """A case path as the user would type it from the working directory (absolute when outside it)."""
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def write_table(rows: list[dict], path: Path) -> None:
    """All rows, one table: CSV (atomic) or Parquet (pyarrow)."""
    from .case import write_atomic_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise CaseError(str(path), "output", "Parquet needs pyarrow (pip install pyarrow), or use .csv") from None
        tmp = path.with_suffix(".parquet.tmp")
        pq.write_table(pa.Table.from_pylist([r | {"case": _rel(r["case"])} for r in rows]), tmp)
        os.replace(tmp, path)
        return
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS} | {"case": _rel(r["case"])})
    write_atomic_text(path, buf.getvalue())


def clearance_plot(rows: list[dict], path: Path, fm_req: float = 0.44) -> None:
    """q_f against q_design per case and gain set: filled markers cleared, open ones not."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        if not r["error"]:
            groups.setdefault((Path(r["case"]).stem, r["gains"]), []).append(r)
    qd_all = [r["q_design"] for r in rows if r["q_design"]]
    for k, ((case, gains), rs) in enumerate(sorted(groups.items())):
        rs = sorted(rs, key=lambda r: r["q_design"])
        x = [r["q_design"] for r in rs]
        y = [r["q_f"] for r in rs]
        c = f"C{k % 10}"
        ax.plot(x, y, "-", color=c, label=f"{case} / {gains}")
        for r in rs:
            ax.plot(r["q_design"], r["q_f"], "o", color=c, mfc=c if r["cleared"] else "white", ms=7)
    if qd_all:
        q = np.linspace(min(qd_all), max(qd_all), 2)
        ax.plot(q, (1 + fm_req) * q, "k--", lw=1, label=f"q_f = (1 + {fm_req}) q_d (required)")
    ax.set_xlabel("design dynamic pressure q_d")
    ax.set_ylabel("flutter dynamic pressure q_f")
    ax.set_title("Flutter clearance (filled: FM, GM and PM requirements met)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_sweep(spec: SweepSpec, progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """Every task of the spec on its executor; writes the table and the plot when the spec names them."""
    rows = execute(run_task, spec.tasks, spec.executor, spec.workers, spec.scheduler, progress)
    if spec.output is not None:
        write_table(rows, spec.output)
    if spec.plot is not None:
        clearance_plot(rows, spec.plot, spec.requirements["FM"])
    return rows
