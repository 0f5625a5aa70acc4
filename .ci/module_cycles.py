#!/usr/bin/env python3
"""Fails when two top-level modules of one crate import each other, directly
or through others (issue 18's "no import cycle between modules").

A crate's top-level module is a file or folder under its `src/`; a submodule
counts as its parent. An edge a -> b is any `crate::b` path in a's code
(tests and doc comments left out). Usage: module_cycles.py [CRATE_SRC ...],
by default every `src/*/src` and `api/src`.
"""
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def top_module(src: Path, file: Path) -> str:
    rel = file.relative_to(src)
    name = rel.parts[0]
    return name[:-3] if name.endswith(".rs") else name


def code_of(text: str) -> str:
    text = text.split("#[cfg(test)]")[0]
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("//"))


def edges(src: Path) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for file in src.rglob("*.rs"):
        a = top_module(src, file)
        if a in ("lib", "main"):
            continue
        targets = set(re.findall(r"\bcrate::([a-z_][a-z0-9_]*)", code_of(file.read_text())))
        graph.setdefault(a, set()).update(t for t in targets if t != a)
    return graph


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def main() -> int:
    crates = [Path(a) for a in sys.argv[1:]] or sorted(REPO.glob("src/*/src")) + [REPO / "api/src"]
    bad = 0
    for src in crates:
        found = cycle(edges(src))
        name = src.parent.name
        if found:
            print(f"{name}: import cycle {' -> '.join(found)}")
            bad += 1
        else:
            print(f"{name}: no import cycle between its {len(edges(src))} modules")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
