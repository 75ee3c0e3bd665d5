"""The package's structure: a diamond of layers, sim <- {train, verify} <- export <- the
command layer (pirlhfi), each importing only the layers below it (train and verify not each
other); the module import graph has no cycle, no module uses another module's private name,
and argparse lives in the command layer only."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# folder -> import prefix
FOLDERS = {
    "sim": "pirlhfi.sim",
    "train": "pirlhfi.train",
    "verify": "pirlhfi.verify",
    "export": "pirlhfi.export",
    "pirlhfi": "pirlhfi",
}
# layer -> the layers it may import (besides itself): the diamond
MAY_IMPORT = {
    "pirlhfi.sim": set(),
    "pirlhfi.train": {"pirlhfi.sim"},
    "pirlhfi.verify": {"pirlhfi.sim"},
    "pirlhfi.export": {"pirlhfi.sim", "pirlhfi.train", "pirlhfi.verify"},
    "pirlhfi": {"pirlhfi.sim", "pirlhfi.train", "pirlhfi.verify", "pirlhfi.export"},
}


def _modules() -> dict[str, Path]:
    """Every Python module of the package by its dotted name."""
    out = {}
    for folder, prefix in FOLDERS.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            parts = list(path.relative_to(REPO / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([prefix, *parts])] = path
    return out


MODULES = _modules()


def _layer(name: str) -> str:
    """The layer (its import prefix) a module belongs to."""
    for prefix in sorted(FOLDERS.values(), key=len, reverse=True):
        if name == prefix or name.startswith(prefix + "."):
            return prefix
    raise AssertionError(name)


def _resolve(name: str) -> str | None:
    """The package module an imported dotted name refers to (a module, or a name in one)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, names imported from it, line) for every import of the file, nested ones too."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, [a.name for a in node.names], node.lineno))
    return out


def _edges() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for mod, path in MODULES.items():
        for target, names, _ in _imports(path):
            for full in [target, *(f"{target}.{n}" for n in names)]:
                dep = _resolve(full)
                if dep is not None and dep != mod and not mod.startswith(dep + "."):
                    graph[mod].add(dep)
    return graph


def test_the_package_is_found():
    assert {"pirlhfi.sim.loop", "pirlhfi.train.env", "pirlhfi.verify.sil"} <= set(MODULES)
    assert {"pirlhfi.export.codegen", "pirlhfi.sim.scenarios"} <= set(MODULES)
    assert "pirlhfi.commands.sil" in MODULES and "pirlhfi.config" in MODULES


def _side_imports(edges: dict[str, set[str]]) -> list[str]:
    return [
        f"{m} imports {d}: {_layer(m)} may import only {sorted(MAY_IMPORT[_layer(m)]) or 'itself'}"
        for m, deps in edges.items()
        for d in deps
        if _layer(d) != _layer(m) and _layer(d) not in MAY_IMPORT[_layer(m)]
    ]


def test_layers_form_the_diamond():
    bad = _side_imports(_edges())
    assert not bad, "\n".join(bad)


def test_the_diamond_check_catches_a_side_or_upward_import():
    """verify -> train (across the diamond) and sim -> export (upwards) are both reported."""
    planted = {"pirlhfi.verify.sil": {"pirlhfi.train.env"}, "pirlhfi.sim.loop": {"pirlhfi.export"}}
    assert len(_side_imports(planted)) == 2


def test_the_import_graph_has_no_cycle():
    graph = _edges()
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycle = [*stack[stack.index(d) :], d] if d in stack else [m, d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d, [*stack, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_no_module_uses_another_modules_private_names():
    bad = []
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        aliases = {}  # local name -> package module it is bound to
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    private = a.name.startswith("_") and not a.name.startswith("__")
                    if private and _resolve(node.module) not in (None, mod):
                        bad.append(f"{mod}:{node.lineno} imports {node.module}.{a.name}")
                    sub = _resolve(f"{node.module}.{a.name}")
                    if sub == f"{node.module}.{a.name}":
                        aliases[a.asname or a.name] = sub
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname and _resolve(a.name) == a.name:
                        aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                bad.append(f"{mod}:{node.lineno} uses {aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(bad)


def test_argparse_only_in_the_command_layer():
    users = [
        m
        for m, path in MODULES.items()
        if any(t == "argparse" for t, _, _ in _imports(path))
        and not (m.startswith("pirlhfi.commands") or m == "pirlhfi.cli")
    ]
    assert not users, users


def test_the_firmware_folder_imports_no_python():
    assert not list((REPO / "firmware_c").rglob("*.py"))[1:], "only firmware_c/__init__.py"


@pytest.mark.parametrize(
    "package", [p for p in sorted(MODULES) if MODULES[p].name == "__init__.py"]
)
def test_every_name_in_a_packages_all_exists(package):
    """``from package import *`` works: no __all__ names a module that moved away."""
    exec(f"from {package} import *", {})
