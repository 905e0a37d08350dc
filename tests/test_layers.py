"""The package's import graph (read from the source with `ast`, every import, also inside
functions): no cycle, and the inference path never reaches the trainer."""
from __future__ import annotations

import ast
from pathlib import Path

from helpers import ROOT

PKG = ROOT / "dpiu_jax"
INFERENCE = ("dpiu_jax.evaluation", "dpiu_jax.predictor", "dpiu_jax.model", "dpiu_jax.models",
             "dpiu_jax.compile_cache", "dpiu_jax.checkpoint", "dpiu_jax.intent")


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def graph() -> dict[str, set[str]]:
    mods = {_module(p): p for p in PKG.rglob("*.py")}
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                # `from pkg import sub` imports the submodule; `from mod import name`, the module
                names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in mods
                         else node.module for a in node.names]
            edges[m] |= {n for n in names if n in mods and n != m}
    return edges


def _reach(edges, start):
    seen, todo = set(), [start]
    while todo:
        for n in edges[todo.pop()]:
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def test_no_import_cycle():
    edges = graph()
    # a package's own __init__ importing its submodules is not a cycle of concern
    for m in edges:
        back = {n for n in _reach(edges, m) if m in _reach(edges, n) and not n.startswith(m + ".")
                and not m.startswith(n + ".")}
        assert not back, f"{m} is in an import cycle with {sorted(back)}"


def test_inference_never_imports_the_trainer():
    edges = graph()
    for m in INFERENCE:
        train = sorted(n for n in _reach(edges, m) | {m} if n.startswith("dpiu_jax.train"))
        assert not train, f"{m} reaches {train}"
