#!/usr/bin/python3
"""Checks that the repository's documents hold together:

1. every relative link in every *.md file ([text](path), [text](path#anchor), [text](#anchor),
   and [label]: path definitions) names a file or folder that exists, and every anchor
   names a heading of the linked .md file (GitHub's rule: lower case, punctuation dropped,
   spaces to hyphens, -1, -2 ... for repeated headings);
2. every "docs/model.md §N" or "model.md §N" citation, in any text file below, names a
   section "## N." of docs/model.md;
3. no *.c, *.h, *.ini, *.md, *.py, *.sh, *.in or meson.build file cites a document the
   repository does not hold: the specification files by their names, or a path into the
   shared folder beside the clone.

  check_docs.py [SOURCE_DIR]      prints each problem; exit 0 when there is none
  check_docs.py --self-test       runs the checks on a small tree with known faults and
                                  exits 0 only when each one is found, and no other
"""
import os
import re
import sys
import tempfile

SKIP_DIRS = {".git", "subprojects", "__pycache__"}
SOURCE_EXT = (".c", ".h", ".ini", ".md", ".py", ".sh", ".in")
# Built by pieces so this file does not cite them itself.
FOREIGN = [n + ".md" for n in ("MODEL", "INTERFACE", "STYLE", "ARCHITECTURE")]
FOREIGN_RE = re.compile(r"(?<![\w/.-])(" + "|".join(re.escape(n) for n in FOREIGN) + r")\b"
                        r"|\.\./" + "shared" + r"\b|/work/" + "shared" + r"\b")

LINK_RE = re.compile(r"(?<!\!)\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
IMAGE_RE = re.compile(r"!\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
DEF_RE = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+\"[^\"]*\")?\s*$")
HEADING_RE = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
SECTION_RE = re.compile(r"(?:docs/)?model\.md §(\d+)")


def walk(root):
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x not in SKIP_DIRS and not x.startswith("build")
                         and not (d == root and x.startswith(".")))
        for f in sorted(files):
            yield os.path.join(d, f)


def strip_code(text):
    """The text with fenced blocks and inline code spans blanked (links there are not links),
    line structure kept."""
    out, fence = [], None
    for line in text.split("\n"):
        m = re.match(r"^\s{0,3}(```+|~~~+)", line)
        if fence:
            if m and m.group(1)[0] == fence[0] and len(m.group(1)) >= len(fence):
                fence = None
            out.append("")
            continue
        if m:
            fence = m.group(1)
            out.append("")
            continue
        out.append(re.sub(r"(`+)(.+?)\1", lambda c: " " * len(c.group(0)), line))
    return "\n".join(out)


def slug(heading):
    """GitHub's anchor for a heading's text."""
    h = re.sub(r"`", "", heading)
    h = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", h)  # a link in a heading keeps its text
    h = h.strip().lower()
    h = re.sub(r"[^\w\- ]", "", h)
    return h.replace(" ", "-")


_anchors = {}


def anchors(path):
    if path not in _anchors:
        seen, out = {}, set()
        with open(path, encoding="utf-8") as f:
            text = strip_code(f.read())
        for line in text.split("\n"):
            m = HEADING_RE.match(line)
            if not m:
                continue
            s = slug(m.group(2))
            n = seen.get(s, 0)
            seen[s] = n + 1
            out.add(s if n == 0 else "%s-%d" % (s, n))
        _anchors[path] = out
    return _anchors[path]


_links = [0]


def check_links(root, md, problems):
    with open(md, encoding="utf-8") as f:
        text = strip_code(f.read())
    rel = os.path.relpath(md, root)
    # Link text may run over several lines: match on the whole text, number by offset.
    found = [(m.start(), m.group(1)) for r in (LINK_RE, IMAGE_RE) for m in r.finditer(text)]
    offset = 0
    for line in text.split("\n"):
        m = DEF_RE.match(line)
        if m:
            found.append((offset, m.group(1)))
        offset += len(line) + 1
    for at, t in sorted(found):
        lineno = text.count("\n", 0, at) + 1
        _links[0] += 1
        if re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I):  # http:, https:, mailto:
            continue
        path, _, anchor = t.partition("#")
        target = os.path.normpath(os.path.join(os.path.dirname(md), path)) if path else md
        if not os.path.realpath(target).startswith(os.path.realpath(root) + os.sep) and \
                os.path.realpath(target) != os.path.realpath(root):
            problems.append("%s:%d: link %s leaves the repository" % (rel, lineno, t))
            continue
        if not os.path.exists(target):
            problems.append("%s:%d: link %s: no such file" % (rel, lineno, t))
            continue
        if anchor:
            if not target.endswith(".md") or os.path.isdir(target):
                problems.append("%s:%d: link %s: anchor into a file that is not "
                                "markdown" % (rel, lineno, t))
            elif anchor not in anchors(target):
                problems.append("%s:%d: link %s: %s has no heading #%s"
                                % (rel, lineno, t, os.path.relpath(target, root), anchor))


def check(root):
    """Every problem found below root, one line each."""
    model = os.path.join(root, "docs", "model.md")
    problems = []
    sections = set()
    if os.path.exists(model):
        with open(model, encoding="utf-8") as f:
            sections = set(re.findall(r"^## (\d+)\. ", f.read(), re.M))
    else:
        problems.append("docs/model.md is missing")
    n_md = n_files = 0
    for path in walk(root):
        name = os.path.basename(path)
        if not (name.endswith(SOURCE_EXT) or name == "meson.build"):
            continue
        if os.path.realpath(path) == os.path.realpath(__file__):
            continue
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except (UnicodeDecodeError, OSError):
            continue  # a binary fuzz input that happens to end in .ini
        n_files += 1
        rel = os.path.relpath(path, root)
        for lineno, line in enumerate(text.split("\n"), 1):
            for m in FOREIGN_RE.finditer(line):
                problems.append("%s:%d: cites %s, which the repository does not hold"
                                % (rel, lineno, m.group(0)))
            for n in SECTION_RE.findall(line):
                if n not in sections:
                    problems.append("%s:%d: cites docs/model.md §%s, which has no such "
                                    "section" % (rel, lineno, n))
        if name.endswith(".md"):
            n_md += 1
            check_links(root, path, problems)
    return problems, n_md, n_files


SELF_TEST = {
    "docs/model.md": "# M\n\n## 1. Mesh\n\n## 2. Flow\n\n## Open points\n\n## Open points\n",
    "README.md": ("[ok](docs/model.md#1-mesh) [ok](docs/model.md#open-points-1) [ok](#top)\n"
                  "# Top\n"
                  "[bad anchor](docs/model.md#3-shape) [missing](docs/none.md)\n"
                  "[outside](../elsewhere.md) `[in code](nowhere.md)` [two\nlines](docs/x.md)\n"
                  "see docs/model.md §2 and docs/model.md §7\n"
                  "[ref]: docs/gone.md\n"),
    "src/a.c": "/* as " + FOREIGN[0] + " says, and " + FOREIGN[1] + " */\n",
    "src/b.h": "/* the specification in ../" + "shared/spec */\n",
    "designs/d.ini": "; " + FOREIGN[3] + "\n",
    "src/meson.build": "# " + FOREIGN[2] + " and model.md §1\n",
}
SELF_TEST_FAULTS = ["README.md:3: link docs/model.md#3-shape", "README.md:3: link docs/none.md",
                    "README.md:4: link ../elsewhere.md", "README.md:4: link docs/x.md",
                    "README.md:6: cites docs/model.md §7", "README.md:7: link docs/gone.md", "src/a.c:1: cites " + FOREIGN[0],
                    "src/a.c:1: cites " + FOREIGN[1], "src/b.h:1: cites ../" + "shared",
                    "designs/d.ini:1: cites " + FOREIGN[3],
                    "src/meson.build:1: cites " + FOREIGN[2]]


def self_test():
    with tempfile.TemporaryDirectory() as root:
        for name, text in SELF_TEST.items():
            os.makedirs(os.path.dirname(os.path.join(root, name)), exist_ok=True)
            with open(os.path.join(root, name), "w", encoding="utf-8") as f:
                f.write(text)
        problems, _, _ = check(root)
    missed = [f for f in SELF_TEST_FAULTS if not any(p.startswith(f) for p in problems)]
    extra = [p for p in problems if not any(p.startswith(f) for f in SELF_TEST_FAULTS)]
    for m in missed:
        print("self-test: not found: " + m)
    for e in extra:
        print("self-test: a false alarm: " + e)
    print("docs self-test: %d of %d faults found, %d false alarms"
          % (len(SELF_TEST_FAULTS) - len(missed), len(SELF_TEST_FAULTS), len(extra)))
    return 1 if missed or extra else 0


def main(argv):
    if len(argv) > 1 and argv[1] == "--self-test":
        return self_test()
    root = os.path.abspath(argv[1] if len(argv) > 1 else
                           os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    problems, n_md, n_files = check(root)
    for p in problems:
        print(p)
    print("docs: %d markdown files with %d links, %d files scanned, %d problems"
          % (n_md, _links[0], n_files, len(problems)))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
