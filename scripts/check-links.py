#!/usr/bin/env python3
"""Checks the relative links and images of the documentation (stdlib only).

    python3 scripts/check-links.py              # check README.md, docs/*.md, docs/guide/src/**/*.md
    python3 scripts/check-links.py FILE.md ...  # check these files only
    python3 scripts/check-links.py --stage DIR  # copy the guide into DIR for mdBook (see below)

Every relative link and image must name an existing file or folder of the repository, resolved
against the folder of the file that holds it. A link with `#anchor` into a Markdown file (or
into the same file) must name one of its headings, by the slug rules of GitHub and mdBook:
lowercase, spaces to `-`, punctuation dropped, `-1`, `-2`, ... for repeated headings; an
explicit `<a id="...">` or `<a name="...">` counts as well. Links with a scheme (`https:`,
`mailto:`, ...) are not followed. Code spans and fenced code blocks are skipped.

The guide's pages refer to images where they are in the repository (`docs/images/`, e.g.
`../../images/x.png` from `docs/guide/src/`), so they show on GitHub and this checker resolves
them. mdBook copies only what is under the book's `src/`, so `--stage DIR` copies
`docs/guide` to DIR, copies `docs/images` to `DIR/src/images` and points every image link that
resolves into `docs/images` at that copy; `scripts/check-docs.sh` builds the book from DIR.

Exit status: 0 when every link resolves, 1 otherwise (each broken link is printed as
`file:line: link: what is missing`), 2 on bad usage.
"""

import os
import re
import shutil
import sys
import unicodedata

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GUIDE = os.path.join(ROOT, "docs", "guide")
IMAGES = os.path.join(ROOT, "docs", "images")

FENCE = re.compile(r"^\s{0,3}(```+|~~~+)")
CODE_SPAN = re.compile(r"(`+)(.+?)\1")
# [text](target) and ![alt](target); the text may hold one level of brackets (an image in a link).
INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^()\s]*(?:\([^()\s]*\)[^()\s]*)*)"
                    r"(?:\s+(?:\"[^\"]*\"|'[^']*'))?\s*\)")
REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
HTML_ATTR = re.compile(r"<(?:img|a|source)\b[^>]*?\b(?:src|href)\s*=\s*[\"']([^\"']+)[\"']", re.I)
HTML_ID = re.compile(r"<a\b[^>]*?\b(?:id|name)\s*=\s*[\"']([^\"']+)[\"']", re.I)
ATX = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def doc_files():
    """README.md, docs/*.md and every Markdown file of the guide's src/."""
    files = [os.path.join(ROOT, "README.md")]
    docs = os.path.join(ROOT, "docs")
    files += sorted(os.path.join(docs, f) for f in os.listdir(docs) if f.endswith(".md"))
    src = os.path.join(GUIDE, "src")
    for folder, _, names in sorted(os.walk(src)):
        files += sorted(os.path.join(folder, n) for n in names if n.endswith(".md"))
    return [f for f in files if os.path.isfile(f)]


def lines_outside_code(text):
    """(line number, line) of the lines outside fenced code blocks."""
    fence = None
    for number, line in enumerate(text.split("\n"), 1):
        m = FENCE.match(line)
        if m:
            mark = m.group(1)[0]
            if fence is None:
                fence = mark
            elif fence == mark:
                fence = None
            continue
        if fence is None:
            yield number, line


def heading_text(raw):
    """The text of a heading as rendered: links to their text, code and emphasis marks off."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", raw)
    text = re.sub(r"<[^>]+>", "", text)
    return text.replace("`", "")


def slug_github(text):
    out = []
    for ch in text.lower():
        cat = unicodedata.category(ch)
        if ch == " ":
            out.append("-")
        elif ch == "-" or cat[0] in "LMN" or cat == "Pc":
            out.append(ch)
    return "".join(out)


def slug_mdbook(text):
    out = []
    for ch in text:
        if ch.isalnum() or ch in "_-":
            out.append(ch.lower() if ch.isascii() else ch)
        elif ch.isspace():
            out.append("-")
    return "".join(out)


_anchor_cache = {}


def anchors(path):
    """Every anchor a Markdown file offers, by either slug rule."""
    if path in _anchor_cache:
        return _anchor_cache[path]
    with open(path, encoding="utf-8") as f:
        text = f.read()
    found = set()
    seen = {slug_github: {}, slug_mdbook: {}}
    for _, line in lines_outside_code(text):
        for m in HTML_ID.finditer(line):
            found.add(m.group(1))
        m = ATX.match(line)
        if not m:
            continue
        title = heading_text(m.group(2))
        for rule, counts in seen.items():
            slug = rule(title)
            n = counts.get(slug, 0)
            counts[slug] = n + 1
            found.add(slug if n == 0 else f"{slug}-{n}")
    _anchor_cache[path] = found
    return found


def links(text):
    """(line number, target) of every link, image and reference definition outside code."""
    for number, line in lines_outside_code(text):
        bare = CODE_SPAN.sub(lambda m: " " * len(m.group(0)), line)
        for m in INLINE.finditer(bare):
            yield number, m.group(1).strip("<>")
        m = REFDEF.match(bare)
        if m:
            yield number, m.group(1).strip("<>")
        for m in HTML_ATTR.finditer(bare):
            yield number, m.group(1)


def check_file(path):
    """The broken links of one file, as printable lines."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    rel = os.path.relpath(path, ROOT)
    problems = []
    for number, target in links(text):
        if not target or SCHEME.match(target) or target.startswith("//"):
            continue
        file_part, _, anchor = target.partition("#")
        file_part = file_part.split("?")[0]
        if file_part:
            if file_part.startswith("/"):
                resolved = os.path.normpath(os.path.join(ROOT, file_part.lstrip("/")))
            else:
                resolved = os.path.normpath(os.path.join(os.path.dirname(path), file_part))
            resolved = resolved.replace("%20", " ")
            if not os.path.exists(resolved):
                shown = os.path.relpath(resolved, ROOT)
                problems.append(f"{rel}:{number}: {target}: no such file {shown}")
                continue
        else:
            resolved = path
        if anchor and os.path.isfile(resolved) and resolved.endswith(".md"):
            if anchor not in anchors(resolved):
                shown = os.path.relpath(resolved, ROOT)
                problems.append(f"{rel}:{number}: {target}: no heading #{anchor} in {shown}")
    return problems


def stage(dest):
    """Copies the guide to dest for mdBook, with docs/images inside its src/."""
    dest = os.path.abspath(dest)
    if os.path.exists(dest):
        shutil.rmtree(dest)
    shutil.copytree(GUIDE, dest)
    copied = os.path.join(dest, "src", "images")
    shutil.copytree(IMAGES, copied)
    src = os.path.join(GUIDE, "src")
    image_link = re.compile(r"(!\[[^\]]*\]\()([^)\s]+)")
    html_img = re.compile(r"(<img\b[^>]*?\bsrc\s*=\s*[\"'])([^\"']+)", re.I)
    for folder, _, names in os.walk(src):
        for name in names:
            if not name.endswith(".md"):
                continue
            original = os.path.join(folder, name)
            staged = os.path.join(dest, "src", os.path.relpath(original, src))

            def into_copy(m, folder=folder, staged=staged):
                target = m.group(2)
                if SCHEME.match(target):
                    return m.group(0)
                resolved = os.path.normpath(os.path.join(folder, target))
                if os.path.commonpath([resolved, IMAGES]) != IMAGES:
                    return m.group(0)
                inside = os.path.join(copied, os.path.relpath(resolved, IMAGES))
                return m.group(1) + os.path.relpath(inside, os.path.dirname(staged))

            with open(original, encoding="utf-8") as f:
                text = f.read()
            text = image_link.sub(into_copy, text)
            text = html_img.sub(into_copy, text)
            with open(staged, "w", encoding="utf-8") as f:
                f.write(text)


def main(argv):
    if argv[:1] == ["--stage"]:
        if len(argv) != 2:
            print("usage: check-links.py --stage DIR", file=sys.stderr)
            return 2
        stage(argv[1])
        return 0
    if any(a.startswith("-") for a in argv):
        print(__doc__, file=sys.stderr)
        return 2
    files = [os.path.abspath(a) for a in argv] or doc_files()
    problems = []
    for path in files:
        problems += check_file(path)
    for p in problems:
        print(p)
    count = len(files)
    if problems:
        print(f"check-links: {len(problems)} broken links in {count} files", file=sys.stderr)
        return 1
    print(f"check-links: every relative link of {count} files resolves", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
