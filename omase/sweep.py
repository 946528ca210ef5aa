"""Flutter clearance and margins over many conditions, through one pluggable executor.

A sweep spec (YAML, ``format: omase-sweep/1``) lists case files (one per Mach number or mass case: each
carries its own aerodynamics and structure), design dynamic pressures and gain sets; every combination is
one task. A task loads its case in the worker (one model per worker process, cached there; nothing set
up is ever pickled), runs the verified clearance of :func:`omase.analysis.clearance` and returns one table
row. Executors: ``serial``, ``process`` (a process pool, one BLAS thread per worker) and ``dask``
(``dask.distributed``: a ``LocalCluster`` or any scheduler address).

Rows are appended to ``<output>.partial.jsonl`` as they complete and the table (CSV or Parquet) is
published atomically at the end: a worker that dies loses only its own condition (marked failed with the
reason), and ``omase sweep --resume`` keeps the rows already computed and runs only the missing or
failed conditions. The table holds no wall times, so a rerun reproduces it byte for byte.

    format: omase-sweep/1
    cases: [cases/goland/goland.yaml]        # relative to the spec file
    q_design: [1000.0, 2000.0]               # optional (default: each case's own)
    gains: {nominal: null, doubled: {scale: 2.0}, off: {scale: 0.0}}   # optional; or {G: [[...]]}
    requirements: {FM: 0.44, GM: 6.0, PM: 60.0}                        # optional (the paper's)
    executor: {kind: process, workers: 2}    # serial | process | dask (+ scheduler: tcp://host:8786)
    output: sweep.csv                        # .csv or .parquet, relative to the spec file
    plot: sweep.png                          # optional clearance plot (.png)
    verify: true                             # optional: the exact check of every condition (default)
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from .analysis import Q_UNITS, REQUIREMENTS, clearance, model_of
from .case import load_case, number, path_text, read_yaml
from .errors import CaseError
from .fits import stored_fit_path
from .outputs import case_files, save_png, target, write_atomic, write_atomic_text

FORMAT = "omase-sweep/1"
EXECUTORS = ("serial", "process", "dask")
SPEC_KEYS = ("format", "cases", "q_design", "gains", "requirements", "executor", "output", "plot", "verify")
EXECUTOR_KEYS = ("kind", "workers", "scheduler")
MAX_WORKERS = 1024  # worker processes of a sweep or a design run (spec and command-line options alike)
MAX_TASKS = 100_000  # conditions in one spec
MAX_GAIN_ENTRIES = 10_000  # entries of one gain matrix
COLUMNS = [
    "case",
    "case_name",
    "q_design",
    "gains",
    "q_f",
    "omega_f",
    "FM",
    "q_f_exact",
    "gm_min_db",
    "pm_min_deg",
    "stable_at_q_design",
    "verified",
    "cleared",
    "reasons",
    "error",
    "key",
]


@dataclass
class Task:
    """One condition: a case file, a design dynamic pressure (None: the case's), a named gain set."""

    case: str
    q_design: float | None
    gains: str
    gain_rule: dict | None  # None: the case's gains; {"scale": s} or {"G": [[...]]}
    requirements: dict
    verify: bool = True
    files: dict = field(default_factory=dict)  # sha256 of the case's files when the spec was read

    @property
    def key(self) -> str:
        """A fingerprint of everything that determines this condition's row: the case's files (YAML, NPZ, stored
        fit) by content, the design dynamic pressure, the gain rule, the requirements and whether it is verified.
        ``--resume`` keeps a row only when its key is this one, so a changed spec or case is recomputed."""
        doc = {  # by content only (file names without folders): the same key on every machine and clone
            "files": self.files,
            "q_design": self.q_design,
            "gains": self.gains,
            "rule": self.gain_rule,
            "requirements": self.requirements,
            "verify": self.verify,
        }
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=float).encode()).hexdigest()[:32]


def case_digest(case_path: str) -> tuple[dict[str, str], str | None]:
    """sha256 of every file the case reads and of its stored fit (only the YAML's when the case does not load:
    that condition's row reports the error), and the case's unit system (None when it does not load)."""
    try:
        case = load_case(case_path)
        files, units = case_files(case) + [stored_fit_path(case)], case.units
    except CaseError:
        files, units = [Path(case_path)], None
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files if f.is_file()}, units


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
    verify: bool = True
    q_unit: str = ""  # the cases' dynamic-pressure unit (empty when they mix unit systems)

    def without_verification(self) -> None:
        """Skip the exact check of every condition (``--no-verify``)."""
        self.verify = False
        for t in self.tasks:
            t.verify = False


def _number(file: str, where: str, v, positive: bool = True) -> float:
    """A number of the spec, by the case reader's rule (finite, at most 1e30 in magnitude: a gain scale of 1e300
    or a q_design of 1e308 is refused, not computed)."""
    return number(file, where, v, positive=positive)  # positive: zero refused too


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep spec before anything runs; every error names the file and the field
    (CaseError, exit 2): unknown or misspelt keys, wrong types, NaN, sizes beyond the limits, outputs that
    cannot be written."""
    path = Path(path)
    file = str(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise CaseError(file, "", "must be a mapping")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise CaseError(file, str(unknown[0]), f"unknown key (allowed: {', '.join(SPEC_KEYS)})")
    if data.get("format") != FORMAT:
        raise CaseError(file, "format", f"must be {FORMAT!r}, got {data.get('format')!r}")
    base = path.parent
    cases = data.get("cases")
    if not isinstance(cases, list) or not cases or not all(isinstance(c, str) for c in cases):
        raise CaseError(file, "cases", "must be a non-empty list of case files")
    case_paths = []
    for i, c in enumerate(cases):
        p = (base / path_text(file, f"cases[{i}]", c)).resolve()
        if not p.is_file():
            raise CaseError(file, f"cases[{i}]", f"case file {c!r} not found")
        case_paths.append(str(p))
    qd = data.get("q_design", [None])
    if not isinstance(qd, list) or not qd:
        raise CaseError(file, "q_design", "must be a non-empty list of dynamic pressures")
    qd = [None if q is None else _number(file, f"q_design[{i}]", q) for i, q in enumerate(qd)]
    gains = data.get("gains", {"case": None})
    if not isinstance(gains, dict) or not gains:
        raise CaseError(file, "gains", "must be a mapping of gain-set names to null, {scale: s} or {G: matrix}")
    for name, rule in gains.items():
        if rule is None:
            continue
        if not isinstance(rule, dict) or len(rule) != 1 or next(iter(rule)) not in ("scale", "G"):
            raise CaseError(file, f"gains.{name}", "must be null, {scale: s} or {G: matrix}")
        if "scale" in rule:
            _number(file, f"gains.{name}.scale", rule["scale"], positive=False)
        if "G" in rule:
            G = rule["G"]
            if not isinstance(G, list) or not all(isinstance(r, list) for r in G):
                raise CaseError(file, f"gains.{name}.G", "must be a matrix (a list of rows) of numbers")
            if not G or len({len(r) for r in G}) != 1:
                raise CaseError(file, f"gains.{name}.G", "must be a rectangular matrix (rows of equal length)")
            if sum(len(r) for r in G) > MAX_GAIN_ENTRIES:
                raise CaseError(file, f"gains.{name}.G", f"more than {MAX_GAIN_ENTRIES} entries")
            for r in G:
                for x in r:
                    _number(file, f"gains.{name}.G", x, positive=False)
    req = dict(REQUIREMENTS)
    raw_req = data.get("requirements") or {}
    if not isinstance(raw_req, dict):
        raise CaseError(file, "requirements", "must be a mapping {FM: ..., GM: ..., PM: ...}")
    for k, v in raw_req.items():
        if k not in ("FM", "GM", "PM"):
            raise CaseError(file, f"requirements.{k}", "known requirements: FM, GM [dB], PM [deg]")
        req[k] = _number(file, f"requirements.{k}", v)
    ex = data.get("executor", {"kind": "serial"})
    if isinstance(ex, str):
        ex = {"kind": ex}
    if not isinstance(ex, dict):
        raise CaseError(file, "executor", "must be a kind (serial, process, dask) or {kind: ..., workers: ...}")
    unknown = [k for k in ex if k not in EXECUTOR_KEYS]
    if unknown:
        raise CaseError(file, f"executor.{unknown[0]}", f"unknown key (allowed: {', '.join(EXECUTOR_KEYS)})")
    kind = ex.get("kind", "serial")
    if not isinstance(kind, str) or kind not in EXECUTORS:
        raise CaseError(file, "executor.kind", f"must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    workers = ex.get("workers", os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise CaseError(file, "executor.workers", f"must be an integer in 1..{MAX_WORKERS}, got {workers!r}")
    scheduler = ex.get("scheduler")
    if scheduler is not None and not isinstance(scheduler, str):
        raise CaseError(file, "executor.scheduler", f"must be an address such as tcp://host:8786, got {scheduler!r}")
    verify = data.get("verify", True)
    if not isinstance(verify, bool):
        raise CaseError(file, "verify", f"must be true or false, got {verify!r}")
    n_tasks = len(case_paths) * len(qd) * len(gains)
    if n_tasks > MAX_TASKS:
        raise CaseError(file, "cases", f"{n_tasks} conditions, more than the limit of {MAX_TASKS}")
    out = data.get("output")
    if out is not None and (
        not isinstance(out, str) or not path_text(file, "output", out).endswith((".csv", ".parquet"))
    ):
        raise CaseError(file, "output", f"must end in .csv or .parquet, got {out!r}")
    plot = data.get("plot")
    if plot is not None and (not isinstance(plot, str) or not path_text(file, "plot", plot).endswith(".png")):
        raise CaseError(file, "plot", f"must be a .png file, got {plot!r}")
    inputs = [file, *case_paths]
    out_p = None if out is None else target((base / out).resolve(), f"{file}: output", inputs)
    plot_p = None if plot is None else target((base / plot).resolve(), f"{file}: plot", inputs)
    facts = {c: case_digest(c) for c in case_paths}  # read once, when the spec is: the key of every row
    tasks = [
        Task(c, q, str(g), rule, req, verify, facts[c][0]) for c in case_paths for q in qd for g, rule in gains.items()
    ]
    units = {u for _, u in facts.values() if u is not None}
    q_unit = Q_UNITS.get(units.pop(), "") if len(units) == 1 else ""  # the plot's unit (none when they mix)
    return SweepSpec(file, tasks, kind, workers, scheduler, out_p, plot_p, req, verify, q_unit)


@lru_cache(maxsize=8)
def _model(case_path: str):
    """The case and its model, once per worker process (the stored fit, or a fit made here)."""
    case = load_case(case_path)
    return case, model_of(case, warn=lambda _msg: None)


def run_task(task: Task) -> dict:
    """The verified clearance of one condition -> one row (errors are reported in the row, not raised)."""
    row = dict.fromkeys(COLUMNS, None)
    row |= {"case": task.case, "q_design": task.q_design, "gains": task.gains, "error": "", "reasons": ""}
    row["key"] = task.key  # before the model is built (an automatic fit stored on the way changes the files)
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
                Gr = np.asarray(task.gain_rule["G"], float)
                if Gr.shape != G.shape:
                    raise CaseError(task.case, f"gains.{task.gains}.G", f"expected shape {G.shape}, got {Gr.shape}")
                G = Gr
        cl = clearance(case, model, case.q_max, q_d, task.verify, task.requirements, G=G, n_q=61)
        fr, mr, v = cl.flutter, cl.margins, cl.verification
        gm = pm = None
        if mr is not None and mr.stable:
            gms = [
                abs(getattr(lp, k).value)
                for lp in mr.loops
                for k in ("gm_pos", "gm_neg")
                if getattr(lp, k).value is not None
            ]
            pms = [
                abs(getattr(lp, k).value)
                for lp in mr.loops
                for k in ("pm_pos", "pm_neg")
                if getattr(lp, k).value is not None
            ]
            gm = min(gms) if gms else None
            pm = min(pms) if pms else None
        row |= {
            "q_f": fr.q_f,
            "omega_f": fr.omega_f,
            "FM": cl.fm,
            "q_f_exact": v.q_f_exact,
            "gm_min_db": gm,
            "pm_min_deg": pm,
            "stable_at_q_design": bool(mr.stable) if mr is not None else not fr.unstable_roots_at_start,
            "verified": bool(v.ok) if v.checked else None,
            "cleared": bool(cl.cleared),
            "reasons": "; ".join(cl.reasons),
        }
    except Exception as exc:  # one bad condition must not lose the others
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["cleared"] = False
    return row


def _limit_threads() -> None:
    threadpool_limits(1)


def execute(
    fn: Callable,
    tasks: list,
    kind: str = "serial",
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_result: Callable[[int, object], None] | None = None,
    on_lost: Callable[[int, str], object] | None = None,
) -> list:
    """``[fn(t) for t in tasks]`` on the chosen executor, results in task order.

    ``on_result(i, result)`` is called as each task completes; a task whose worker died gets
    ``on_lost(i, reason)`` as its result (default: the exception is raised)."""
    n = len(tasks)
    out: list = [None] * n
    done = 0

    def finish(i, r):
        nonlocal done
        out[i] = r
        done += 1
        if on_result:
            on_result(i, r)
        if progress:
            progress(done, n)

    if kind == "serial":
        for i, t in enumerate(tasks):
            finish(i, fn(t))
        return out
    if kind == "process":
        import multiprocessing
        from concurrent.futures.process import BrokenProcessPool

        ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_limit_threads) as pool:
            futs = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
            for f in as_completed(futs):
                i = futs[f]
                try:
                    r = f.result()
                except BrokenProcessPool as exc:
                    if on_lost is None:
                        raise
                    r = on_lost(i, f"worker process died ({type(exc).__name__})")
                finish(i, r)
        return out
    if kind == "dask":
        try:
            from dask.distributed import Client, LocalCluster
            from dask.distributed import as_completed as dask_completed
        except ImportError:
            raise CaseError("executor", "kind", "dask needs dask.distributed (pip install 'omase[dask]')") from None
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(scheduler or cluster)
        try:
            futs = client.map(fn, tasks, pure=False)
            index = {f.key: i for i, f in enumerate(futs)}
            for f in dask_completed(futs):
                i = index[f.key]
                try:
                    r = f.result()
                except Exception as exc:
                    if on_lost is None:
                        raise
                    r = on_lost(i, f"worker lost ({type(exc).__name__}: {exc})")
                finish(i, r)
            return out
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    raise ValueError(f"unknown executor {kind!r}")


def _rel(path: str) -> str:
    """A case path as the user would type it from the working directory (absolute when outside it)."""
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        # 10 significant digits: the last digits of a full repr differ between runs (BLAS and process-pool
        # round-off at 1e-14), and a committed table must reproduce byte for byte.
        return f"{v:.10g}"
    return v


def write_table(rows: list[dict], path: Path) -> None:
    """All rows, one table: CSV or Parquet (pyarrow), published atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise CaseError(str(path), "output", "Parquet needs pyarrow (pip install pyarrow), or use .csv") from None
        table = pa.Table.from_pylist([{k: r.get(k) for k in COLUMNS} | {"case": _rel(r["case"])} for r in rows])
        write_atomic(path, lambda fh: pq.write_table(table, fh))
        return
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r.get(k)) for k in COLUMNS} | {"case": _rel(r["case"])})
    write_atomic_text(path, buf.getvalue())


def read_table(path: Path) -> list[dict]:
    """Rows of an existing CSV or Parquet table (for ``--resume``)."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def clearance_plot(rows: list[dict], path: Path, fm_req: float = 0.44, q_unit: str = "") -> None:
    """q_f against q_design per case and gain set: filled markers cleared, open ones not. Gain sets by colour,
    cases by marker and line style, so curves that coincide (two cases with the same q_f) stay visible."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        if not r["error"] and r["q_f"] is not None:
            groups.setdefault((Path(r["case"]).stem, r["gains"]), []).append(r)
    cases = sorted({c for c, _ in groups})
    gain_sets = sorted({g for _, g in groups})
    styles = [("s", "-", 11), ("o", "--", 7), ("^", ":", 5), ("D", "-.", 3)]  # later cases smaller, drawn on top
    qd_all = [r["q_design"] for r in rows if r["q_design"]]
    for (case, gains), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["q_design"])
        x = [r["q_design"] for r in rs]
        y = [r["q_f"] for r in rs]
        c = f"C{gain_sets.index(gains) % 10}"
        marker, ls, ms = styles[cases.index(case) % len(styles)]
        ax.plot(x, y, ls, color=c, lw=1.2, label=f"{case} / {gains}")
        for r in rs:
            ax.plot(r["q_design"], r["q_f"], marker, color=c, mfc=c if r["cleared"] else "white", ms=ms, alpha=0.85)
    if qd_all:
        q = np.linspace(min(qd_all), max(qd_all), 2)
        ax.plot(q, (1 + fm_req) * q, "k--", lw=1, label=f"q_f = (1 + {fm_req}) q_d (required)")
    unit = f" [{q_unit}]" if q_unit else ""
    ax.set_xlabel(f"design dynamic pressure q_d{unit}")
    ax.set_ylabel(f"flutter dynamic pressure q_f{unit}")
    ax.set_title("Flutter clearance (filled: FM, GM and PM requirements met, verified)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_png(fig, path, dpi=120)
    plt.close(fig)


def _partial_path(output: Path) -> Path:
    return output.with_name(output.name + ".partial.jsonl")


def _resumed(spec: SweepSpec) -> dict[str, dict]:
    """Rows of a previous run of this spec that completed without error, by their key (the table, then the partial
    log). A row without a key, or one that cannot be read back, is recomputed; a table this sweep did not write
    (another header) is refused rather than overwritten."""
    if spec.output is None:
        return {}
    rows: list[dict] = []
    if spec.output.is_file():
        try:
            table = read_table(spec.output)
        except Exception as exc:
            raise CaseError(str(spec.output), "", f"--resume: not a table omase sweep wrote ({exc})") from None
        if table and set(table[0]) != set(COLUMNS):
            raise CaseError(
                str(spec.output),
                "",
                "--resume: not a table this version of omase sweep wrote (other columns); "
                "move it away or name another output",
            )
        for r in table:
            try:
                rows.append(_typed(r))
            except (TypeError, ValueError):
                continue  # a cell that is not a number: recompute that condition
    part = _partial_path(spec.output)
    if part.is_file():
        for line in part.read_bytes().decode("utf-8", "replace").splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # the last line of a killed run may be cut short
            if isinstance(r, dict):
                rows.append(r)
    out = {}
    for r in rows:
        if r.get("error") or not isinstance(r.get("key"), str):
            continue
        out[r["key"]] = r | {"case": str(Path(str(r.get("case"))).resolve())}
    return out


def _typed(r: dict) -> dict:
    """A CSV row back to numbers and booleans."""
    out = {}
    for k, v in r.items():
        if v == "":
            out[k] = None if k not in ("error", "reasons") else ""
        elif v in ("True", "False"):
            out[k] = v == "True"
        elif k in ("q_design", "q_f", "omega_f", "FM", "q_f_exact", "gm_min_db", "pm_min_deg"):
            out[k] = float(v)
        else:
            out[k] = v
    return out


def run_sweep(spec: SweepSpec, progress: Callable[[int, int], None] | None = None, resume: bool = False) -> list[dict]:
    """Every task of the spec on its executor (with ``resume``, only those a previous run did not finish);
    rows are logged as they complete; the table and the plot are written when the spec names them."""
    done = _resumed(spec) if resume else {}
    rows: list[dict | None] = []
    todo: list[tuple[int, Task]] = []
    for i, t in enumerate(spec.tasks):
        prev = done.get(t.key) if done else None
        rows.append(prev)
        if prev is None:
            todo.append((i, t))
    part = _partial_path(spec.output) if spec.output is not None else None
    log: list[str] = []
    if part is not None and part.is_file() and resume:
        log = [json.dumps(r, default=float) for r in rows if r is not None]  # the rows kept, nothing unreadable

    def on_result(j, r):
        rows[todo[j][0]] = r
        if part is not None:
            log.append(json.dumps(r, default=float))
            write_atomic_text(part, "\n".join(log) + "\n")

    def on_lost(j, reason):
        t = todo[j][1]
        row = dict.fromkeys(COLUMNS, None) | {"case": t.case, "q_design": t.q_design, "gains": t.gains, "key": t.key}
        return row | {"error": reason + " (rerun with --resume)", "cleared": False, "reasons": ""}

    execute(run_task, [t for _, t in todo], spec.executor, spec.workers, spec.scheduler, progress, on_result, on_lost)
    final = [r for r in rows if r is not None]
    if spec.output is not None:
        write_table(final, spec.output)
        if part is not None and part.exists():
            part.unlink()
    if spec.plot is not None:
        clearance_plot(final, spec.plot, spec.requirements["FM"], spec.q_unit)
    return final
