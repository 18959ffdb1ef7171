#!/usr/bin/env python3
"""Fail when the top-level modules of a crate import each other in a cycle.

For every crate (`crates/*/src`, `src`), each top-level module (`X.rs` or
`X/`) is a node; an edge X -> Y is any `crate::Y` path in X's files (in `use`
lines or inline). Prints the graph and exits 1 on a cycle. Test modules
(`#[cfg(test)]` blocks) are included: a test must not need a cycle either.
"""
import pathlib
import re
import sys

root = pathlib.Path(__file__).resolve().parent.parent
crates = sorted(root.glob("crates/*/src")) + [root / "src"]
bad = False
for src in crates:
    mods = {}
    for f in src.rglob("*.rs"):
        rel = f.relative_to(src)
        top = rel.parts[0].removesuffix(".rs")
        if top in ("lib", "main"):
            continue
        mods.setdefault(top, []).append(f)
    edges = {m: set() for m in mods}
    for m, files in mods.items():
        for f in files:
            text = f.read_text()
            for g in re.finditer(r"crate::\{([^}]*)\}", text):
                for name in re.findall(r"(?:^|,)\s*(\w+)", g.group(1)):
                    if name in mods and name != m:
                        edges[m].add(name)
            for name in re.findall(r"crate::(\w+)", text):
                if name in mods and name != m:
                    edges[m].add(name)
    # Depth-first search for a cycle.
    state = {}
    stack = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(edges[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                c = visit(n)
                if c:
                    return c
        state[m] = 2
        stack.pop()
        return None

    cycle = None
    for m in sorted(mods):
        if m not in state:
            cycle = visit(m)
            if cycle:
                break
    name = src.parent.name if src.name == "src" and src.parent != root else "sinew"
    graph = ", ".join(f"{m} -> {{{', '.join(sorted(e))}}}" for m, e in sorted(edges.items()) if e)
    print(f"{name}: {graph or 'no internal imports'}")
    if cycle:
        print(f"  CYCLE: {' -> '.join(cycle)}")
        bad = True
sys.exit(1 if bad else 0)
