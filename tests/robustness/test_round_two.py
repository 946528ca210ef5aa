"""The second hostile-input campaign: a closed pipe never turns a verdict into success, resources are bounded
(refused in seconds, in a child process with an address-space limit), malformed names and settings are refused
in one line naming the field, and outputs never replace what is not a regular file."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest
import yaml
from hostile_support import SECTION, copy_case, fingerprint, one_error_line

LIMITED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))  # 2 GiB: the refusal must not need more
from omase.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _omase_limited(args, cwd, timeout=60):
    """The omase command line in a child process with a 2 GiB address-space limit: (status, stderr, seconds)."""
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", LIMITED, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    return r.returncode, [ln for ln in r.stderr.splitlines() if ln.strip()], time.perf_counter() - t0


@pytest.mark.parametrize("command", ["analyse", "sweep"])
def test_a_closed_pipe_never_turns_a_verdict_into_success(tmp_path, command):
    """`omase analyse case.yaml | true` exited 0 where the unpiped run exits 3 (ase.yaml: GM+ 5.41 dB < 6 dB)."""
    case = copy_case(tmp_path)
    if command == "sweep":
        spec = tmp_path / "spec.yaml"
        spec.write_text(f"format: omase-sweep/1\ncases: [{case}]\nexecutor: serial\noutput: sweep.csv\n")
        target = spec
    else:
        target = case
    alone = subprocess.run(["omase", command, str(target)], capture_output=True, cwd=tmp_path)
    piped = subprocess.run(
        f"omase {command} {target} | true; exit ${{PIPESTATUS[0]}}",
        shell=True,
        executable="/bin/bash",
        cwd=tmp_path,
        capture_output=True,
    )
    assert alone.returncode == 3 and piped.returncode == 3


@pytest.mark.parametrize("args", [["sweep", "SPEC", "--workers", "100000"], ["design", "--jobs", "100000"]])
def test_worker_counts_are_bounded(tmp_path, run, args):
    """--workers 100000 / --jobs 100000 forked until the process limit."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"format: omase-sweep/1\ncases: [{copy_case(tmp_path)}]\nexecutor: serial\n")
    status, _, err = run([str(spec) if a == "SPEC" else a for a in args])
    assert status == 2
    one_error_line(err, args[-2], "1 to 1024")


def test_an_npz_declaring_a_huge_array_is_refused_unread(tmp_path):
    """A few-kB NPZ whose Ms.npy declares (16384, 16384): before, 14.6 s and > 4 GiB before a MemoryError."""
    case = copy_case(tmp_path)
    with np.load(case.with_suffix(".npz")) as d:
        arrays = {k: d[k] for k in d.files}
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (16384, 16384)})
    with zipfile.ZipFile(case.with_suffix(".npz"), "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            if k != "Ms":
                b = io.BytesIO()
                np.save(b, v)
                zf.writestr(f"{k}.npy", b.getvalue())
        zf.writestr("Ms.npy", header.getvalue() + bytes(2_000_000))
    status, err, seconds = _omase_limited(["analyse", case], tmp_path)
    assert status == 2 and seconds < 10
    one_error_line(err, "ase.npz", "Ms", "16384")


@pytest.mark.parametrize(
    "text, words",
    [
        ("gains: [" + ", ".join(["[" + ", ".join(["0.0"] * 1000) + "]"] * 1000) + "]\n", ["larger than", "kB"]),
        ("a: " + "[" * 5000 + "]" * 5000 + "\n", ["nested too deep"]),
    ],
    ids=["1000x1000 gains", "nested 5000 deep"],
)
def test_an_oversized_or_deep_yaml_is_refused_in_seconds(tmp_path, text, words):
    """Before: 43.6 s and 760 MB before the shape error; RecursionError (internal error, exit 1)."""
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    status, err, seconds = _omase_limited(["analyse", bad], tmp_path)
    assert status == 2 and seconds < 10
    one_error_line(err, "bad.yaml", *words)


@pytest.mark.parametrize("field", ["output", "cases"])
def test_a_nul_byte_in_a_sweep_path_is_refused(tmp_path, run, field):
    case = copy_case(tmp_path)
    doc = {"format": "omase-sweep/1", "cases": [str(case)], "executor": "serial", "output": "sweep.csv"}
    doc[field] = "bad\x00.csv" if field == "output" else [f"{case}\x00"]
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(doc))
    status, _, err = run(["sweep", spec])
    assert status == 2
    one_error_line(err, "control character")


def test_a_nul_byte_in_the_fit_name_is_refused(tmp_path, run):
    case = copy_case(tmp_path)
    doc = yaml.safe_load(case.read_text())
    doc["aerodynamics"]["rfa"]["fit"] = "fit\x00.npz"
    case.write_text(yaml.safe_dump(doc))
    status, _, err = run(["analyse", case])
    assert status == 2
    one_error_line(err, "aerodynamics.rfa.fit", "control character")


def test_a_case_name_too_long_for_its_derived_fit_is_refused(tmp_path, run):
    """A 255-byte case file name: its fit's default name `<stem>.rfa.npz` (258 bytes) cannot exist (before: an
    OSError, internal error); a 250-byte one (fit name 253 bytes, its temporary longer) is written."""
    copy_case(tmp_path)
    text = (tmp_path / "ase.yaml").read_text()
    too_long = tmp_path / ("c" * 250 + ".yaml")
    too_long.write_text(text)
    status, _, err = run(["fit", too_long])
    assert status == 2
    one_error_line(err, "aerodynamics.rfa.fit", "255 bytes")
    fits = tmp_path / ("c" * 245 + ".yaml")
    fits.write_text(text)
    status, _, _ = run(["fit", fits])
    assert status in (0, 3) and (tmp_path / ("c" * 245 + ".rfa.npz")).is_file()


def test_a_malformed_blas_thread_count_is_refused(tmp_path, run, monkeypatch):
    monkeypatch.setenv("OMASE_BLAS_THREADS", "abc")
    status, _, err = run(["flutter", copy_case(tmp_path)])
    assert status == 2
    one_error_line(err, "OMASE_BLAS_THREADS", "'abc'")


def test_an_output_that_is_not_a_regular_file_is_never_replaced(tmp_path, run):
    """`rootlocus -o` onto a FIFO (as onto /dev/null as root) replaced it with a regular file."""
    fifo = tmp_path / "plot.png"
    os.mkfifo(fifo)
    before = os.stat(fifo)
    status, _, err = run(["rootlocus", copy_case(tmp_path), "-o", fifo])
    assert status == 2
    one_error_line(err, "-o", "not a regular file")
    assert os.stat(fifo).st_ino == before.st_ino and not fifo.is_file()


def test_a_path_with_a_newline_gives_a_one_line_error(tmp_path, run):
    folder = tmp_path / "two\nlines"
    folder.mkdir()
    status, _, err = run(["analyse", folder / "missing.yaml"])
    assert status == 2
    one_error_line(err, "two\\nlines", "not found")


def test_refusals_leave_the_case_folder_as_it_was(tmp_path, run):
    case = copy_case(tmp_path)
    before = fingerprint(tmp_path)
    run(["sweep", case, "--workers", "0"])
    run(["flutter", case, "--density", "1e30"])
    assert fingerprint(tmp_path) == before
    assert SECTION.is_dir()


def test_a_reference_velocity_that_leaves_no_fit_range_still_answers(tmp_path, run):
    """velocity 1e6 m/s with no stored fit: every root at k < 1e-3, no fit range with four tabulated points (before:
    TypeError in autofit, internal error). The whole table is fitted and the check judges it: not cleared."""
    case = copy_case(tmp_path)
    (tmp_path / "ase.rfa.npz").unlink()
    doc = yaml.safe_load(case.read_text())
    doc["reference"]["velocity"] = 1.0e6
    case.write_text(yaml.safe_dump(doc))
    status, out, _ = run(["analyse", case])
    assert status == 3 and "NOT cleared" in out


@pytest.mark.parametrize("field, value", [("gains.big.scale", 1e300), ("q_design[0]", 1e308)])
def test_sweep_spec_numbers_beyond_any_magnitude_are_refused(tmp_path, run, field, value):
    """A gain scale of 1e300 and a q_design of 1e308 were accepted and computed."""
    doc = {"format": "omase-sweep/1", "cases": [str(copy_case(tmp_path))], "executor": "serial"}
    if field.startswith("gains"):
        doc["gains"] = {"big": {"scale": value}}
    else:
        doc["q_design"] = [value]
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(doc))
    status, _, err = run(["sweep", spec])
    assert status == 2
    one_error_line(err, field, "1e-30 .. 1e30")


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"gains": [(5, 0)]}, ["actuator", "index 5"]),
        ({"struct": {"k": {"Ks": [[5, 5]]}}}, ["k.Ks", "[5, 5]"]),
    ],
    ids=["gain index", "struct entry"],
)
def test_integer_indices_are_validated_like_names(tmp_path, kwargs, words):
    """problem_from_case(..., gains=[(5, 0)]) and struct entries out of range raised IndexError deep inside."""
    from omase.errors import CaseError
    from omase.om import problem_from_case

    with pytest.raises(CaseError) as err:
        problem_from_case(copy_case(tmp_path), **kwargs)
    for w in words:
        assert w in str(err.value)


def _sweep_spec(tmp_path, gains: str, requirements: str = "") -> tuple:
    case = copy_case(tmp_path)
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        f"format: omase-sweep/1\ncases: [{case}]\nq_design: [30000.0]\ngains: {gains}\n{requirements}"
        "executor: serial\noutput: sweep.csv\n"
    )
    return spec, tmp_path / "sweep.csv"


def _csv_rows(path):
    import csv

    with path.open() as fh:
        return {r["gains"]: r for r in csv.DictReader(fh)}


@pytest.mark.parametrize(
    "before, after",
    [
        (("{g: {scale: 1.0}}", ""), ("{g: {scale: 2.0}}", "")),  # a gain set redefined under the same name
        (("{g: null}", ""), ("{g: null}", "requirements: {FM: 0.44, GM: 4.0, PM: 60.0}\n")),  # new requirements
    ],
    ids=["gain set redefined", "requirements changed"],
)
def test_resume_recomputes_what_the_spec_changed(tmp_path, run, before, after):
    """Rows were keyed by (case, q_d, gain-set name) only: --resume kept the stale verdicts. The resumed table must
    equal a clean run of the new spec (run here in another folder)."""
    spec, out = _sweep_spec(tmp_path, *before)
    run(["sweep", spec])
    spec, out = _sweep_spec(tmp_path, *after)
    run(["sweep", spec, "--resume"])
    clean = tmp_path / "clean"
    clean.mkdir()
    cspec, cout = _sweep_spec(clean, *after)
    run(["sweep", cspec])
    got, want = _csv_rows(out), _csv_rows(cout)
    for k in ("q_f", "gm_min_db", "cleared", "reasons", "key"):
        assert got["g"][k] == want["g"][k], k


def test_resume_keeps_rows_whose_key_is_unchanged(tmp_path, run, monkeypatch):
    """The other half: nothing recomputed when nothing changed (run_task is not called again)."""
    import omase.sweep as sw

    spec, out = _sweep_spec(tmp_path, "{g: null, h: {scale: 0.5}}")
    run(["sweep", spec])
    first = out.read_bytes()
    monkeypatch.setattr(sw, "run_task", lambda task: pytest.fail(f"recomputed {task.gains}"))
    status, _, _ = run(["sweep", spec, "--resume"])
    assert out.read_bytes() == first


@pytest.mark.parametrize(
    "damage",
    ["foreign csv", "non-utf8 log", "log line not an object", "bad number"],
)
def test_resume_over_damaged_or_foreign_outputs(tmp_path, run, damage):
    """Each was an internal error (exit 1). A table omase did not write is refused (exit 2, naming it) and left as it
    was; damaged rows of its own are recomputed, and the result equals a clean run."""
    spec, out = _sweep_spec(tmp_path, "{g: null}")
    if damage == "foreign csv":
        out.write_text("a,b\n1,2\n")
        before = out.read_bytes()
        status, _, err = run(["sweep", spec, "--resume"])
        assert status == 2 and out.read_bytes() == before
        one_error_line([e for e in err if not e.startswith("omase sweep:")], "sweep.csv", "--resume")  # past the banner
        return
    run(["sweep", spec])
    clean = out.read_bytes()
    part = out.with_name("sweep.csv.partial.jsonl")
    if damage == "bad number":
        out.write_text(out.read_text().replace(_csv_rows(out)["g"]["q_f"], "1.2.3"))
        assert "1.2.3" in out.read_text()
    else:
        out.unlink()
        part.write_bytes(b"\xff\xfe garbage\n" if damage == "non-utf8 log" else b"[1, 2, 3]\n")
    status, _, err = run(["sweep", spec, "--resume"])
    assert status in (0, 3) and not any("internal error" in e for e in err)
    assert out.read_bytes() == clean


def test_a_picture_write_that_fails_half_way_leaves_the_old_picture(tmp_path):
    """On a full disk a complete ks.png became a truncated one (plain savefig): through save_png the old file stays."""
    import errno

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omase.outputs import save_png

    target = tmp_path / "ks.png"
    fig = plt.figure()
    save_png(fig, target)
    old = target.read_bytes()

    def full_disk(fh, **_):
        fh.write(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    fig.savefig = full_disk
    with pytest.raises(OSError):
        save_png(fig, target)
    plt.close(fig)
    assert target.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["ks.png"]


def test_study_scripts_write_only_through_the_atomic_writer():
    """Every picture, log and marker of the study scripts goes through omase.outputs (save_png, write_atomic_text)."""
    import re

    from omase_test_support import ROOT

    plain = re.compile(r"\.savefig\(|\.write_text\(|\.write_bytes\(|open\([^)]*['\"][wa]b?['\"]")
    offenders = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in sorted((ROOT / "cases").rglob("*.py"))
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if plain.search(line)
    ]
    assert offenders == []


BAH = SECTION.parents[0] / "bah" / "nastran"


def _bah_import(out, mach):
    files = ["--op4", str(BAH / "bah_plane_qhh.op4"), "--f06", str(BAH / "bah_plane_qhh.f06")]
    # A manual 4-lag fit: these tests are about publishing, and the automatic fit (verified candidates) costs 8.6 s
    # an import against 1.5 s.
    fit = ["--n-lags", "4"]
    return ["import-nastran", str(BAH / "bah_plane_qhh.bdf"), *files, *fit, "--mach", mach, "-o", str(out)]


def _consistent_case(path):
    """The case a reader sees: loads, and its stored fit is the one made from its own tables (read_fit checks)."""
    from omase.case import load_case
    from omase.fits import read_fit, stored_fit_path

    case = load_case(path)
    read_fit(case, stored_fit_path(case))
    return case.name


def test_a_kill_while_an_import_publishes_leaves_the_old_or_the_new_case(tmp_path, run, monkeypatch):
    """A kill between the publishing renames left the old YAML beside the new NPZ (a 'Mach 0.2' case of Mach 0
    data). Killed at every rename into the case folder, the case a reader sees is the old one complete or the new
    one complete; the next import leaves only the new case's files, and removes a dead import's scratch folder."""
    import omase.outputs as outputs

    out = tmp_path / "bah.yaml"
    assert run(_bah_import(out, "0.2"))[0] == 0
    old = _consistent_case(out)
    real = os.replace
    seen = []
    for kill_at in (1, 2, 3):
        calls = []

        def replace(src, dst, kill_at=kill_at, calls=calls):
            if os.path.dirname(os.fspath(dst)) == str(tmp_path):
                calls.append(dst)
                if len(calls) == kill_at:
                    raise KeyboardInterrupt  # the process dies here
            return real(src, dst)

        monkeypatch.setattr(outputs.os, "replace", replace)
        status, _, _ = run(_bah_import(out, "0.0"))
        monkeypatch.setattr(outputs.os, "replace", real)
        assert status == 130
        seen.append(_consistent_case(out))
        assert seen[-1] in (old, old.replace("Mach 0.2", "Mach 0"))
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    scratch = tmp_path / ".omase-import-killed"
    scratch.mkdir()
    (scratch / "owner.pid").write_text(dead.stdout.strip())
    assert run(_bah_import(out, "0.0"))[0] == 0
    new = _consistent_case(out)
    assert new == old.replace("Mach 0.2", "Mach 0")
    doc = yaml.safe_load(out.read_text())
    named = {doc["structure"]["npz"], doc["aerodynamics"]["npz"], doc["aerodynamics"]["rfa"]["fit"]}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(named | {"bah.yaml"})


def test_import_to_a_non_yaml_output_names_the_option(tmp_path, run):
    """`-o case.npz` named the vanished scratch file `.omase-import-.../case.npz`."""
    status, out, err = run(_bah_import(tmp_path / "case.npz", "0.2"))
    assert status == 2 and out == ""
    one_error_line(err, "-o", "YAML")
    assert list(tmp_path.iterdir()) == []


def test_a_garbage_op4_prints_nothing_on_stdout(tmp_path, run):
    """pyNastran printed INFO lines ('rc2 big=...') on stdout, the command's answer channel."""
    garbage = tmp_path / "g.op4"
    garbage.write_bytes(np.random.default_rng(0).bytes(3000))
    args = _bah_import(tmp_path / "g.yaml", "0.2")
    args[args.index("--op4") + 1] = str(garbage)
    status, out, err = run(args)
    assert status == 2 and out == ""
    one_error_line(err, "g.op4")


def test_openmdao_disk_margins_refuse_the_skew_the_cli_refuses(tmp_path):
    from omase.errors import CaseError
    from omase.om import problem_from_case

    with pytest.raises(CaseError, match="skew: must be between -1 and 1"):
        problem_from_case(copy_case(tmp_path), disk={"skew": 1.0})


def test_a_nan_actuator_input_is_named_as_the_user_set_it(tmp_path):
    """A NaN actuator_a surfaced as the internal pencil array 'F0'."""
    import openmdao.api as om

    from omase.om import problem_from_case

    prob = problem_from_case(copy_case(tmp_path))
    prob.set_val("actuator_a", np.nan)
    with pytest.raises(om.AnalysisError, match="input 'actuator_a'"):
        prob.run_model()
