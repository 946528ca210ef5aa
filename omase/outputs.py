"""Where and how omase writes: atomically, never over one of its inputs, never a half-written file.

Every file omase writes goes through a temporary file in the target's folder (named ``.<name>.<random>.omase.tmp``)
and a rename, so a reader sees the old file or the new one, never a partial one; a write killed half-way
leaves only such a temporary, which the next write into that folder removes once it is stale. Before
anything is computed, every output a command was told to write is checked: it must not be one of the
command's inputs (or a file the case reads), and its folder must be writable.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path

from .errors import CaseError

TMP_SUFFIX = ".omase.tmp"
NAME_MAX = 255  # bytes in one path component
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
    import numpy as np

    write_atomic(Path(path), lambda fh: np.savez(fh, **arrays))


def case_files(case) -> list[Path]:
    """Every file a case reads (its YAML and NPZ files) and its stored fit: never a target of another write."""
    out = []
    if case.path is not None:
        out.append(Path(case.path))
    for name in getattr(case, "input_files", []) or []:
        out.append(case.directory / name)
    return out
