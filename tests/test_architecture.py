"""The import structure of omase/ is the one docs/architecture.md describes: layers that import only downwards, no
import cycle, no private name taken from another module. Read from the code with the standard library's ``ast``
(every import, at module level or inside a function)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "omase"

# Bottom to top; a module may import its own layer's earlier entries and any lower layer, never a higher one.
# The same list, in words, is docs/architecture.md.
LAYERS = [
    # the package files (empty, or the version), plumbing
    ["", "structure", "aero", "stability", "errors", "outputs", "reproducible"],
    [
        "control_law",
        "structure.beam",
        "structure.basis",
        "structure.modification",
        "case",
        "structure.design_modes",
        "rfa",
        "gaf",
        "aero.theodorsen",
        "aero.strip",
    ],
    [
        "aero.dlm",
        "nastran.op4",
        "nastran.f06",
        "nastran.deck",
        "nastran.controls",
        "nastran.sensors",
        "nastran.importer",
        "nastran",
    ],
    ["statespace", "static_aeroelastic", "objective", "optimality", "descent"],
    [
        "stability.eigen",
        "stability.instability",
        "stability.sensitivity",
        "stability.peaks",
        "stability.damping",
        "stability.flutter",
        "stability.margins",
        "stability.disk",
        "stability.reduced",
    ],
    ["stability.frequency_domain"],
    ["verification"],
    ["autofit"],
    ["fits"],
    ["analysis", "plots"],
    ["sweep", "bench", "commands", "cli"],
    ["om"],
]


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(PKG).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, str | None]]:
    """``(module, imported name)`` of every omase import in a module (the name when ``from m import name``)."""
    tree = ast.parse(path.read_text())
    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)] if node.level > 1 else here
                target = ".".join([*base, *([node.module] if node.module else [])])
            elif node.module and node.module.startswith("omase"):
                target = node.module[len("omase") :].lstrip(".")
            else:
                continue
            for a in node.names:
                sub = f"{target}.{a.name}" if target else a.name
                out.append((sub, None) if sub in modules else (target, a.name))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("omase."):
                    out.append((a.name[len("omase.") :], None))
    return [(m, n) for m, n in out if m in modules and m != name]


def _layer_of(name: str) -> tuple[int, int]:
    """``(layer, place in it)`` of a module: its own entry, else its package's (``om`` holds every ``om.*``)."""
    for match in (lambda p: name == p, lambda p: p and name.startswith(p + ".")):
        for i, layer in enumerate(LAYERS):
            for j, prefix in enumerate(layer):
                if match(prefix):
                    return i, j
    raise AssertionError(f"omase.{name} is in no layer of docs/architecture.md (add it to LAYERS and the doc)")


MODULES = _modules()
EDGES = {m: _imports(m, p, MODULES) for m, p in MODULES.items() if m}


def test_every_module_has_a_layer():
    for m in EDGES:
        _layer_of(m)


def test_imports_go_down_only():
    """A module imports its own layer's earlier modules and lower layers (omase.om is one layer: its own order is
    free, its cycle-freedom is tested below)."""
    up = []
    for m, deps in EDGES.items():
        lm = _layer_of(m)
        for d, _ in deps:
            ld = _layer_of(d)
            same_om = m.startswith("om") and d.startswith("om")
            if ld > lm and not same_om:
                up.append(f"omase.{m} imports omase.{d}")
    assert not up, "\n".join(sorted(set(up)))


def test_no_import_cycle():
    graph = {m: {d for d, _ in deps} for m, deps in EDGES.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(v, path):
        state[v] = 1
        for w in graph.get(v, ()):
            if state.get(w) == 1:
                cycles.append(" -> ".join([*path[path.index(w) :], w]))
            elif w not in state:
                visit(w, [*path, w])
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v, [v])
    assert not cycles, "\n".join(cycles)


def test_no_private_name_across_modules():
    taken = [
        f"omase.{m} takes {d}.{n}"
        for m, deps in EDGES.items()
        for d, n in deps
        if n is not None and n.startswith("_") and not (n.startswith("__") and n.endswith("__"))
    ]
    assert not taken, "\n".join(sorted(taken))


@pytest.mark.parametrize("bad", ["omase.fits", "omase.stability.frequency_domain"])
def test_the_check_sees_an_upward_import(bad, tmp_path):
    """The graph reader finds an upward import where one is written (the tests above cannot pass vacuously)."""
    src = PKG / "statespace.py"
    tree_imports = _imports("statespace", src, MODULES)
    fake = tmp_path / "statespace.py"
    fake.write_text(src.read_text() + f"\nimport {bad}\n")
    found = {d for d, _ in _imports("statespace", fake, MODULES)}
    assert bad[len("omase.") :] in found and bad[len("omase.") :] not in {d for d, _ in tree_imports}
    assert _layer_of(bad[len("omase.") :]) > _layer_of("statespace")
