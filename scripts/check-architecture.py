#!/usr/bin/env python3
"""Keeps docs/ARCHITECTURE.md true.

Fails (exit 1, each problem printed) when:
- a crate of the workspace is not in the code map's table, or the table names a crate that is
  not in the workspace;
- a crate's row names another folder, or other dependencies of ours, than its Cargo.toml;
- a path the page names does not exist. A path is a `code` span that ends in .rs, .toml, .md,
  .py or .sh, or that ends in `/` and starts with a top-level folder of the repository. It is
  looked up from the repository's root (and docs/, the page's folder), then from the folder of the `### `folder/`` section it
  appears in (and that folder's `src/`), then as a path ending inside that folder.

    python3 scripts/check-architecture.py
"""

import os
import re
import sys
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGE = os.path.join(ROOT, "docs", "ARCHITECTURE.md")
TOP = {"agent", "broker-free-ipc", "vision", "controller", "orchestrator", "tests", "docs",
       "examples", "scripts", "benchmarks"}
CHECKED_EXT = (".rs", ".toml", ".md", ".py", ".sh")


def workspace():
    """{package name: (folder, set of our dependencies)} for every workspace member."""
    with open(os.path.join(ROOT, "Cargo.toml"), "rb") as f:
        members = tomllib.load(f)["workspace"]["members"]
    crates = {}
    for m in members:
        with open(os.path.join(ROOT, m, "Cargo.toml"), "rb") as f:
            c = tomllib.load(f)
        crates[c["package"]["name"]] = (m.rstrip("/") + "/", set(c.get("dependencies", {})))
    names = set(crates)
    return {n: (folder, deps & names) for n, (folder, deps) in crates.items()}


def files_under(folder):
    out = []
    for dirpath, dirs, files in os.walk(os.path.join(ROOT, folder)):
        dirs[:] = [d for d in dirs if d not in ("target", ".git")]
        rel = os.path.relpath(dirpath, ROOT)
        out.extend(os.path.join(rel, x) for x in files + dirs)
    return out


def exists(path, section):
    p = path.rstrip("/")
    candidates = [p, os.path.join("docs", p)]
    if section:
        candidates += [os.path.join(section, p), os.path.join(section, "src", p)]
    if any(os.path.exists(os.path.join(ROOT, c)) for c in candidates):
        return True
    if section:
        return any(f == p or f.endswith("/" + p) for f in files_under(section))
    return False


def main():
    problems = []
    crates = workspace()
    text = open(PAGE, encoding="utf-8").read()
    lines = text.split("\n")

    # The code map's table: | `name` | `folder/` | deps |
    rows = {}
    for n, line in enumerate(lines, 1):
        m = re.match(r"\|\s*`([a-z0-9-]+)`\s*\|\s*`([^`]+/)`\s*\|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = (n, m.group(2), set(re.findall(r"`([a-z0-9-]+)`", m.group(3))))
    for name, (folder, deps) in sorted(crates.items()):
        if name not in rows:
            problems.append(f"crate {name} ({folder}) is not on the code map")
            continue
        n, f, listed = rows[name]
        if f != folder:
            problems.append(f"line {n}: crate {name} is in {folder}, the map says {f}")
        listed &= set(crates)
        if listed != deps:
            problems.append(
                f"line {n}: crate {name} depends on {sorted(deps) or 'none of ours'}, "
                f"the map says {sorted(listed) or 'none of ours'}")
    for name in sorted(set(rows) - set(crates)):
        problems.append(f"line {rows[name][0]}: the map names crate {name}, not in the workspace")

    # Every path the page names.
    section = None
    in_code = False
    for n, line in enumerate(lines, 1):
        if line.startswith("```"):
            in_code = not in_code
            continue
        if in_code:
            continue
        h = re.match(r"#{2,3} `([^`]+/)`", line)
        if h:
            section = h.group(1).rstrip("/")
        elif line.startswith("## "):
            section = None
        for span in re.findall(r"`([^`\s]+)`", line):
            if any(ch in span for ch in "<>*{}$:") or span.startswith("http"):
                continue
            if span.endswith(CHECKED_EXT) or (span.endswith("/") and span.split("/")[0] in TOP):
                if not exists(span, section):
                    where = f" (section {section}/)" if section else ""
                    problems.append(f"line {n}: `{span}` does not exist{where}")
    if problems:
        print(f"docs/ARCHITECTURE.md is out of date ({len(problems)}):")
        for p in problems:
            print(f"  {p}")
        return 1
    print(f"docs/ARCHITECTURE.md: {len(crates)} crates on the map with their dependencies, "
          f"every path it names exists")
    return 0


if __name__ == "__main__":
    sys.exit(main())
