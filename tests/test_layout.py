"""The code's layout (issue 24): no import circle among the modules of jaxmvd/ and envs/
(function-level imports counted), no private name imported from another module, no jaxmvd
module over 600 lines. Read from the source with `ast`, nothing imported."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("jaxmvd", "envs")
MAX_LINES = 600


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imports(name: str) -> list:
    """(imported module, imported names) of every import statement of module `name`, at any
    depth (function-level ones too); `from pkg import sub` counts as importing pkg.sub where sub
    is a module."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, ()) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package
                pkg = name.split(".") if is_package else name.split(".")[:-1]
                pkg = pkg[:len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            names = tuple(alias.name for alias in node.names)
            subs = [f"{base}.{n}" for n in names if f"{base}.{n}" in MODULES]
            out += [(s, ()) for s in subs]
            rest = tuple(n for n in names if f"{base}.{n}" not in MODULES)
            if rest:
                out.append((base, rest))
    return out


def graph() -> dict:
    return {name: sorted({m for m, _ in imports(name) if m in MODULES and m != name})
            for name in MODULES}


def find_cycle(edges: dict):
    """One import cycle as a list of modules, or None (depth-first search)."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in edges[node]:
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in edges:
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_cycle_and_none_in_a_tree():
    assert find_cycle({"a": ["b"], "b": ["c"], "c": ["a"]}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": ["b", "c"], "b": ["c"], "c": []}) is None


def test_no_import_cycle():
    assert len(MODULES) > 20
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_name_imported_from_another_module(name):
    bad = [f"{m}.{n}" for m, names in imports(name) if m in MODULES and m != name
           for n in names if n.startswith("_") and not n.startswith("__")]
    assert not bad, f"{name} imports private names {bad}"


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("jaxmvd")))
def test_module_at_most_600_lines(name):
    lines = len(MODULES[name].read_text().splitlines())
    assert lines <= MAX_LINES, f"{MODULES[name].relative_to(ROOT)} has {lines} lines"
