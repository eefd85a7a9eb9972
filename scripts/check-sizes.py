#!/usr/bin/env python3
"""Fails when a Rust source file is over 800 lines or a function over 150 lines.

Every `.rs` file of the workspace counts (tests and benches included; `target/` does not). A
function's length runs from the line of its `fn` to the line of its closing brace; nested
functions and closures count towards the function that holds them, and a nested `fn` is also
measured on its own.

    python3 scripts/check-sizes.py            # exit 1 and the offenders listed
    python3 scripts/check-sizes.py --top 10   # also the ten largest files and functions
"""

import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAX_FILE = 800
MAX_FN = 150
SKIP_DIRS = {"target", ".git", "node_modules"}
FN = re.compile(r"\bfn\s+([A-Za-z_][A-Za-z0-9_]*)")


def rust_files():
    for dirpath, dirs, files in os.walk(ROOT):
        dirs[:] = sorted(d for d in dirs if d not in SKIP_DIRS and not d.startswith("."))
        for f in sorted(files):
            if f.endswith(".rs"):
                yield os.path.join(dirpath, f)


def code_chars(text):
    """Yields (index, char) of the characters outside comments, strings and char literals;
    everything else comes out as a space, so braces in literals do not count."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append("".join(ch if ch == "\n" else " " for ch in text[i:j]))
            i = j
        elif re.match(r'b?r(#*)"', text[i:i + 260]) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'b?r(#*)"', text[i:])
            end = '"' + m.group(1)
            j = text.find(end, i + m.end())
            j = n if j < 0 else j + len(end)
            out.append("".join(ch if ch == "\n" else " " for ch in text[i:j]))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            j = min(j + 1, n)
            out.append("".join(ch if ch == "\n" else " " for ch in text[i:j]))
            i = j
        elif c == "'":
            # a char literal ('x', '\n', '\u{..}') or a lifetime ('a): only the former is skipped
            m = re.match(r"'(\\u\{[0-9a-fA-F]+\}|\\.|[^\\'])'", text[i:i + 12])
            if m:
                out.append(" " * m.end())
                i += m.end()
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    code = code_chars(text)
    assert len(code) == len(text), path
    line_of = [0] * (len(code) + 1)
    line = 1
    for k, ch in enumerate(code):
        line_of[k] = line
        if ch == "\n":
            line += 1
    line_of[len(code)] = line
    found = []
    for m in FN.finditer(code):
        # the body opens at the first `{` after the signature, unless a `;` ends it first
        # (a declaration in a trait or an extern block)
        k = m.end()
        depth_paren = 0
        while k < len(code):
            ch = code[k]
            if ch in "([<" and ch != "<":
                depth_paren += 1
            elif ch in ")]":
                depth_paren -= 1
            elif ch == ";" and depth_paren <= 0:
                k = -1
                break
            elif ch == "{" and depth_paren <= 0:
                break
            k += 1
        if k < 0 or k >= len(code):
            continue
        depth, j = 0, k
        while j < len(code):
            if code[j] == "{":
                depth += 1
            elif code[j] == "}":
                depth -= 1
                if depth == 0:
                    break
            j += 1
        start, end = line_of[m.start()], line_of[j]
        found.append((end - start + 1, m.group(1), start))
    return text.count("\n") + (0 if text.endswith("\n") else 1), found


def main():
    top = 0
    if "--top" in sys.argv:
        top = int(sys.argv[sys.argv.index("--top") + 1])
    bad = []
    files, fns = [], []
    for path in rust_files():
        rel = os.path.relpath(path, ROOT)
        lines, found = functions(path)
        files.append((lines, rel))
        if lines > MAX_FILE:
            bad.append(f"{rel}: {lines} lines (at most {MAX_FILE})")
        for length, name, start in found:
            fns.append((length, f"{rel}:{start} fn {name}"))
            if length > MAX_FN:
                bad.append(f"{rel}:{start}: fn {name} is {length} lines (at most {MAX_FN})")
    if top:
        print(f"largest files:")
        for lines, rel in sorted(files, reverse=True)[:top]:
            print(f"  {lines:5} {rel}")
        print(f"largest functions:")
        for length, where in sorted(fns, reverse=True)[:top]:
            print(f"  {length:5} {where}")
    if bad:
        print(f"{len(bad)} over the limits:")
        for b in bad:
            print(f"  {b}")
        return 1
    print(f"{len(files)} Rust files: none over {MAX_FILE} lines, no function over {MAX_FN} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
