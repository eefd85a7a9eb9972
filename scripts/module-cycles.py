#!/usr/bin/env python3
"""Lists import circles between the modules of each crate of the workspace.

A module is a file under a crate's `src/` (`foo.rs` or `foo/mod.rs` is module `foo`,
`foo/bar.rs` is `foo::bar`). Module A uses module B when A's file names `crate::B`, `super::B`
(resolved against A's parent) or `self::B` in a `use` line or a path. An edge from a module to
its own ancestor is ignored (a child may use its parent's types; the parent declares the child),
and so is an edge into a descendant (a module uses what it declares). What remains must be
acyclic: exit code 1 and the cycles printed otherwise.

    python3 scripts/module-cycles.py [crate-src-dir ...]
"""

import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CRATES = ["controller/src", "vision/src", "broker-free-ipc/src", "agent/protocol/src",
          "agent/src", "orchestrator/src", "orchestrator/scenario/src",
          "orchestrator/runtime/src", "orchestrator/studies/src", "orchestrator/viewer/src",
          "orchestrator/export/src", "tests/src"]


def modules(src):
    mods = {}
    for dirpath, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, f), src)[:-3].split(os.sep)
            if rel[-1] == "mod":
                rel = rel[:-1]
            if rel in (["lib"], ["main"]) or rel[:1] == ["bin"]:
                continue
            mods[tuple(rel)] = os.path.join(dirpath, f)
    return mods


def strip_tests(text):
    i = text.find("#[cfg(test)]")
    return text if i < 0 else text[:i]


def uses(mod, text, mods):
    out = set()
    text = re.sub(r"//[^\n]*", "", strip_tests(text))
    for m in re.finditer(r"\b(crate|super|self)((?:::\w+)+)", text):
        head, path = m.group(1), m.group(2).split("::")[1:]
        base = {"crate": (), "super": mod[:-1], "self": mod}[head]
        full = base + tuple(path)
        # the longest prefix that is a module
        for k in range(len(full), 0, -1):
            if full[:k] in mods:
                out.add(full[:k])
                break
    return out


def cycles(src):
    mods = modules(src)
    graph = {}
    for m, path in mods.items():
        with open(path) as f:
            deps = uses(m, f.read(), mods)
        graph[m] = {d for d in deps if d != m and m[:len(d)] != d and d[:len(m)] != m}
    found, state, stack = [], {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                found.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return found


def main():
    srcs = sys.argv[1:] or [os.path.join(ROOT, c) for c in CRATES]
    bad = 0
    for src in srcs:
        for c in cycles(src):
            bad += 1
            print(f"{os.path.relpath(src, ROOT)}: " + " -> ".join("::".join(m) for m in c))
    if bad:
        print(f"{bad} import circle(s)")
        return 1
    print(f"no import circle in {len(srcs)} crates")
    return 0


if __name__ == "__main__":
    sys.exit(main())
