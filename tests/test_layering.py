"""The layout holds: packages depend one way, the language imports no learning library, no
import cycle among the project's modules (lazy imports included), modules and functions stay
short enough to read."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("spectrl", "envs", "verify", "refine")
#: what each package may import from the project (docs/DESIGN.md §2)
ALLOWED = {
    "spectrl": {"spectrl"},
    "envs": {"envs", "spectrl"},
    "verify": {"verify", "spectrl"},
    "refine": {"refine", "spectrl", "envs", "verify"},
}
LEARNING = {"stable_baselines3", "torch", "gymnasium", "tqdm", "tensorboard"}


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def imported(name: str, f: Path) -> Iterator[str]:
    """Every name an import statement anywhere in ``f`` imports (lazy ones too): ``import a.b``
    gives ``a.b``, ``from a import b`` gives ``a.b`` (a submodule or an attribute of ``a``)."""
    for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
                for _ in range(node.level - 1):
                    pkg = pkg.rpartition(".")[0]
                base = f"{pkg}.{base}" if base else pkg
            yield from (f"{base}.{a.name}" for a in node.names)


def project_graph() -> dict[str, set[str]]:
    mods = modules()

    def owner(target: str) -> str | None:
        while target and target not in mods:
            target = target.rpartition(".")[0]
        return target or None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        for t in imported(m, f):
            o = owner(t)
            if o is not None and o != m:
                graph[m].add(o)
    return graph


def test_packages_depend_one_way() -> None:
    bad = [
        (m, t)
        for m, targets in project_graph().items()
        for t in targets
        if t.split(".")[0] not in ALLOWED[m.split(".")[0]]
    ]
    assert not bad, bad


def test_the_language_imports_no_learning_library() -> None:
    mods = modules()
    bad = [
        (m, t)
        for m, f in mods.items()
        if m.split(".")[0] == "spectrl"
        for t in imported(m, f)
        if t.split(".")[0] in LEARNING
    ]
    assert not bad, bad


def test_no_import_cycle() -> None:
    graph = project_graph()
    state: dict[str, int] = {}
    for start in graph:
        if start in state:
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*path, nxt]))
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(sorted(graph[nxt]))))
                path.append(nxt)


def test_modules_and_functions_stay_short() -> None:
    long_modules, long_functions = [], []
    for m, f in modules().items():
        src = f.read_text(encoding="utf-8")
        if src.count("\n") > 450:
            long_modules.append(m)
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                if node.end_lineno - node.lineno + 1 > 80:
                    long_functions.append(f"{m}.{node.name}")
    assert not long_modules and not long_functions, (long_modules, long_functions)
