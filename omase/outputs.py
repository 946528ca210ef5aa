"""Where and how omase writes: atomically, never over one of its inputs, never a half-written file.

Every file omase writes goes through a temporary file in the target's folder (named ``.<name>.<random>.omase.tmp``)
and a rename, so a reader sees the old file or the new one, never a partial one; a write killed half-way
leaves only such a temporary, which the next write into that folder removes once it is stale. Before
anything is computed, every output a command was told to write is checked: it must not be one of the
command's inputs (or a file the case reads), and its folder must be writable.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import yaml

from .errors import CaseError

TMP_SUFFIX = ".omase.tmp"
NAME_MAX = 255  # bytes in one path component (Linux, macOS, Windows)
STALE_SECONDS = 3600.0  # a temporary of omase's own naming older than this was left by a killed write


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def target(path: str | os.PathLike, option: str, protected: Iterable[str | os.PathLike] = ()) -> Path:
    """Check an output path before anything is computed: not one of ``protected`` (the inputs), a folder that
    exists or can be made, writable. Returns the path; raises a CaseError naming ``option`` (exit 2)."""
    p = Path(path)
    if "\x00" in str(p):
        raise CaseError(option, "", f"a file name with a NUL character: {str(p)!r}")
    if len(p.name.encode("utf-8", "surrogateescape")) > NAME_MAX:
        raise CaseError(
            option, "", f"the file name {p.name[:40]}... is {len(p.name)} characters (at most {NAME_MAX} bytes)"
        )
    for inp in protected:
        if inp is not None and _same(p, Path(inp)):
            raise CaseError(option, "", f"{p} is an input of this command; write the output elsewhere")
    if p.exists() and p.is_dir():
        raise CaseError(option, "", f"{p} is a folder, not a file")
    if p.exists() and not p.is_file():  # a device, FIFO or socket: a rename would replace it with a regular file
        raise CaseError(option, "", f"{p} exists and is not a regular file; name a file")
    folder(p.parent, option)
    if p.exists() and not os.access(p, os.W_OK):
        raise CaseError(option, "", f"{p} is not writable")
    return p


def folder(path: str | os.PathLike, option: str) -> Path:
    """A folder to write into: made if missing; a CaseError naming ``option`` when it cannot be."""
    d = Path(path)
    probe = d
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise CaseError(option, "", f"cannot write into {d}: {probe} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise CaseError(option, "", f"cannot write into {d}: {probe} is not writable")
    try:
        d.mkdir(parents=True, exist_ok=True)
        # Permissions do not tell everything (root, read-only or virtual file systems): try.
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".omase-probe.", suffix=TMP_SUFFIX)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise CaseError(option, "", f"cannot write into {d} ({exc.strerror or exc})") from None
    return d


def clean_stale(directory: Path, now: float | None = None) -> None:
    """Remove temporaries of omase's own naming left in ``directory`` by a killed write."""
    now = time.time() if now is None else now
    try:
        entries = list(directory.iterdir())
    except OSError:
        return
    for f in entries:
        if f.name.startswith(".") and f.name.endswith(TMP_SUFFIX):
            try:
                if now - f.stat().st_mtime > STALE_SECONDS:
                    f.unlink()
            except OSError:
                pass


def write_atomic(path: Path, write) -> None:
    """Write through a temporary file in the same folder and rename, so no file is ever half written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(path.parent)
    # The temporary's name must fit the 255-byte limit too: a long target name is shortened in it.
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:200]}.", suffix=TMP_SUFFIX)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual permissions
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_png(fig, path: str | os.PathLike, dpi: int = 130, **savefig) -> Path:
    """A matplotlib figure as a PNG, atomically (a full disk or a kill leaves the old picture, never half of one)."""
    path = Path(path)
    write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi, **savefig))
    return path


def write_atomic_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file atomically."""
    write_atomic(Path(path), lambda fh: fh.write(text.encode()))


def save_npz_atomic(path: str | os.PathLike, **arrays) -> None:
    """Write an NPZ file atomically."""
    write_atomic(Path(path), lambda fh: np.savez(fh, **arrays))


def case_files(case) -> list[Path]:
    """Every file a case reads (its YAML and NPZ files) and its stored fit: never a target of another write."""
    out = []
    if case.path is not None:
        out.append(Path(case.path))
    for name in getattr(case, "input_files", []) or []:
        out.append(case.directory / name)
    return out


SCRATCH_PREFIX = ".omase-import-"  # staging folders of `omase import-nastran`, beside the case they publish
_DATA_SUFFIXES = (".npz", ".rfa.npz", ".design.npz", ".law.npz")  # the data files save_case and save_fit name


def staging_folder(parent: Path) -> Path:
    """A scratch folder in ``parent`` marked with this process's id; scratch folders of processes that are gone
    (an import killed half-way) are removed first."""
    for d in parent.glob(SCRATCH_PREFIX + "*"):
        try:
            pid = int((d / "owner.pid").read_text())
            os.kill(pid, 0)  # alive: another import is running here
            continue
        except (OSError, ValueError):
            pass
        shutil.rmtree(d, ignore_errors=True)
    d = Path(tempfile.mkdtemp(dir=parent, prefix=SCRATCH_PREFIX))
    (d / "owner.pid").write_text(str(os.getpid()))
    return d


def _data_name(name: str, stem: str, generation: str) -> str:
    rest = name[len(stem) :]
    return f"{stem}.{generation}{rest}"


def _case_data(doc: dict) -> list[tuple[tuple[str, ...], str]]:
    """(key path, file name) of every data file a case YAML names."""
    out = []
    for path in (("structure", "npz"), ("structure", "design"), ("aerodynamics", "npz"), ("control", "law", "npz")):
        node = doc
        for k in path:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, str):
            out.append((path, node))
    return out


def publish_case(staging: Path, out: Path) -> Path:
    """Publish a case written into ``staging`` (its YAML named like ``out``, data files ``<stem>.npz``, ...) so that
    a reader only ever sees the old case complete or the new one complete.

    A first import keeps the plain names. Over an existing case the data files get names of their own generation
    (``<stem>.<sha256[:12] of their contents>.npz``, the fit named in ``aerodynamics.rfa.fit``), are moved in beside
    the old ones, and the YAML that names them replaces the old YAML in one rename: the commit. Only then are the
    data files an import of this name wrote before (plain or generation names) and the new YAML does not name
    removed; a kill before that leaves them, and the next import removes them."""
    stem, parent = out.stem, out.parent
    staged_yaml = staging / out.name
    data = sorted(p for p in staging.iterdir() if p.name != out.name and p.name != "owner.pid")
    if out.exists():
        h = hashlib.sha256()
        for p in data:
            h.update(p.name.encode() + p.read_bytes())
        generation = h.hexdigest()[:12]
        doc = yaml.safe_load(staged_yaml.read_text())
        renamed = {p.name: _data_name(p.name, stem, generation) for p in data if p.name.startswith(stem)}
        for path, name in _case_data(doc):
            node = doc
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = renamed.get(name, name)
        fit = f"{stem}.rfa.npz"
        if fit in renamed:
            doc.setdefault("aerodynamics", {}).setdefault("rfa", {})["fit"] = renamed[fit]
        write_atomic_text(staged_yaml, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
        for p in data:
            os.replace(p, parent / renamed.get(p.name, p.name))
    else:
        for p in data:
            os.replace(p, parent / p.name)
    os.replace(staged_yaml, out)  # the commit: the YAML names the data it was written with
    new = yaml.safe_load(out.read_text())
    keep = {name for _, name in _case_data(new)} | {((new.get("aerodynamics") or {}).get("rfa") or {}).get("fit")}
    ours = re.compile(re.escape(stem) + r"(\.[0-9a-f]{12})?(" + "|".join(re.escape(x) for x in _DATA_SUFFIXES) + ")$")
    default_fit = f"{stem}.rfa.npz"
    for p in parent.iterdir():
        if (
            ours.fullmatch(p.name)
            and p.name not in keep
            and not (p.name == default_fit and "fit" not in new["aerodynamics"].get("rfa", {}))
        ):
            try:
                p.unlink()
            except OSError:
                pass
    return out
