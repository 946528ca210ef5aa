"""Reading an input's files: YAML text (strict: no duplicate keys, few aliases, small) and NPZ archives (sizes
read from the headers before anything is decompressed)."""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import CaseError, short
from .fields import path_text


def load_npz(file: str, yaml_dir: Path, rel: Any, where: str) -> tuple[str, dict[str, np.ndarray]]:
    path = yaml_dir / path_text(file, where, rel)
    if not path.is_file():
        raise CaseError(file, where, f"file not found: {path}")
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":
            raise CaseError(str(path), "", "not an NPZ archive (numpy.savez writes a zip file)")
    _npz_sizes(str(path))
    try:
        with np.load(path, allow_pickle=False) as data:
            return str(path), {k: data[k] for k in data.files}
    except Exception as exc:
        raise CaseError(str(path), "", f"not a readable NPZ file ({exc})") from None


MAX_NPZ_ELEMENTS = 20_000_000  # in all arrays of one NPZ file (160 MB of float64): far above any modal model


def _npz_sizes(file: str) -> None:
    """Read every member's header (shape and dtype) before anything is decompressed: a small archive that declares
    a huge array is refused in milliseconds, not after gigabytes of inflation."""
    total = 0
    try:
        with zipfile.ZipFile(file) as zf:
            for info in zf.infolist():
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, _ = read(fh)  # the header only
                total += math.prod(shape)
                if total > MAX_NPZ_ELEMENTS:
                    raise CaseError(
                        file,
                        info.filename.removesuffix(".npy"),
                        f"declares shape {shape}: more than {MAX_NPZ_ELEMENTS:,} numbers in the file, refused unread",
                    )
    except CaseError:
        raise
    except Exception as exc:
        raise CaseError(file, "", f"not a readable NPZ file ({exc})") from None


# A case or sweep spec is text of a few kB (matrices live in NPZ files); 256 kB parse in about 5 s.
MAX_YAML_BYTES = 256_000


MAX_ALIASES = 50  # YAML aliases a file may use (none is needed; a few nested ones can expand to gigabytes)


class _StrictLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses duplicate keys and more than MAX_ALIASES aliases."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases = getattr(self, "_aliases", 0) + 1
            if self._aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise _YamlRefused(f"more than {MAX_ALIASES} YAML aliases (line {mark.line + 1}): refused")
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:
                dup = False
            if dup:
                raise _YamlRefused(f"duplicate key {short(key)} at line {key_node.start_mark.line + 1}")
            if isinstance(key, (str, int, float, bool)):
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


class _YamlRefused(Exception):
    pass


def read_yaml(path: str | os.PathLike):
    """The YAML document of an input file; a missing, non-text or invalid file is a one-line CaseError (as are
    duplicate keys, YAML aliases beyond a small budget and files larger than a case can be)."""
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise CaseError(file, "", "file not found")
    if path.stat().st_size > MAX_YAML_BYTES:
        raise CaseError(
            file, "", f"larger than {MAX_YAML_BYTES // 1000} kB: not a case or spec file (matrices go in NPZ)"
        )
    try:
        return yaml.load(path.read_text(), Loader=_StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except _YamlRefused as exc:
        raise CaseError(file, "", str(exc)) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise CaseError(file, "", f"not valid YAML{line}") from None
    except UnicodeDecodeError:
        raise CaseError(file, "", "not a text file") from None
    except RecursionError:
        raise CaseError(file, "", "YAML nested too deep (a case is a few levels deep)") from None
