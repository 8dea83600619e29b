"""The repo stands alone: it cites no file outside itself, and every docs page it cites exists.

* No file of the repo (every file git tracks or would track, .git excluded) refers to the
  design notes this project started from, which live outside it: the shared work directory,
  its design notes and style guide, or the paper's text file. What the code relies on from them
  is written up in docs/ (model.md, paper-corrections.md).
* Every relative link of every Markdown file resolves to a file, and its #anchor to a heading
  (GitHub's slug) or an explicit ``<a id=...>`` of the target page.
* Every ``docs/<page>.md`` or ``docs/<page>.md#anchor`` cited anywhere (comments, docstrings,
  YAML, Markdown prose), taken from the repo root, exists, and so does its anchor.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
# Written split so that this file does not match itself.
OUTSIDE = ("/work/" + "shared", "shared/" + "design", "shared/" + "paper", "MODEL_" + "NOTES",
           "robust_path_following" + ".txt")
STYLE = "STYLE" + ".md"  # the shared style guide; the repo has none of its own
ARCHITECTURE = "docs/ARCHITECTURE.md"  # the integrator redraws it at the end of issue 12

FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
EXPLICIT_ANCHOR = re.compile(r"""<a\s+(?:id|name)\s*=\s*["']([^"']+)["']""")
MD_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
INLINE_CODE = re.compile(r"`[^`]*`")
DOCS_CITATION = re.compile(r"(?<![\w/.-])(docs/[\w./-]+?\.md)(?:#([\w-]+))?")


def repo_files() -> list[pathlib.Path]:
    """Every file of the checkout that git tracks or would track (untracked but not ignored)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                             cwd=ROOT, capture_output=True, check=True, timeout=60).stdout
        names = [n for n in out.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout (an unpacked sdist)
        skip = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache"}
        names = []
        for dirpath, dirnames, filenames in os.walk(ROOT):
            dirnames[:] = [d for d in dirnames if d not in skip and not d.endswith(".egg-info")]
            names += [os.path.relpath(os.path.join(dirpath, f), ROOT) for f in filenames]
    return sorted(ROOT / n for n in names if (ROOT / n).is_file())


def text_of(path: pathlib.Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def rel(path: pathlib.Path) -> str:
    try:
        return path.relative_to(ROOT).as_posix()
    except ValueError:  # a file outside the checkout (the checks' own test)
        return str(path)


def outside_references(files) -> list[str]:
    """'file:line: text' of every line citing a file outside the repo."""
    patterns = OUTSIDE if (ROOT / STYLE).exists() else (*OUTSIDE, STYLE)
    hits = []
    for path in files:
        text = text_of(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if any(p in line for p in patterns):
                hits.append(f"{rel(path)}:{n}: {line.strip()}")
    return hits


def github_slug(heading: str) -> str:
    """The anchor GitHub derives from a heading: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text only
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def markdown_lines(text: str):
    """(line number, line) of the lines outside fenced code blocks."""
    fenced = False
    for n, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield n, line


def anchors_of(path: pathlib.Path) -> set[str]:
    out: set[str] = set()
    seen: dict[str, int] = {}
    for _, line in markdown_lines(path.read_text(encoding="utf-8")):
        out.update(EXPLICIT_ANCHOR.findall(line))
        m = HEADING.match(line)
        if m:
            s = github_slug(m.group(2))
            k = seen.get(s, 0)
            seen[s] = k + 1
            out.add(s if k == 0 else f"{s}-{k}")
    return out


def check_target(base: pathlib.Path, target: str, anchor: str | None) -> str | None:
    """None if base/target (and its anchor) exists, else what is wrong."""
    path = (base / target).resolve() if target else None
    if path is not None and not path.exists():
        return f"{target}: no such file"
    if anchor:
        page = path
        if page is None or page.suffix != ".md":
            return None if page is None else f"{target}#{anchor}: anchor into a non-Markdown file"
        if anchor not in anchors_of(page):
            return f"{target}#{anchor}: no such anchor in {rel(page)}"
    return None


def broken_markdown_links(files) -> list[str]:
    bad = []
    for path in files:
        if path.suffix != ".md":
            continue
        for n, line in markdown_lines(path.read_text(encoding="utf-8")):
            for target in MD_LINK.findall(INLINE_CODE.sub("", line)):
                if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
                    continue
                file_part, _, anchor = target.partition("#")
                if not file_part:  # #anchor within this page
                    if anchor not in anchors_of(path):
                        bad.append(f"{rel(path)}:{n}: #{anchor}: no such anchor")
                    continue
                why = check_target(path.parent, file_part, anchor or None)
                if why:
                    bad.append(f"{rel(path)}:{n}: {why}")
    return bad


def broken_docs_citations(files) -> list[str]:
    bad = []
    for path in files:
        text = text_of(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            for page, anchor in DOCS_CITATION.findall(line):
                why = check_target(ROOT, page, anchor or None)
                if why:
                    bad.append(f"{rel(path)}:{n}: {why}")
    return bad


@pytest.fixture(scope="module")
def files():
    found = repo_files()
    assert any(rel(f) == "cpmctl/control/tfl.py" for f in found)  # it saw the tree
    return found


def test_no_file_cites_the_notes_outside_the_repo(files):
    hits = outside_references([f for f in files if rel(f) != ARCHITECTURE])
    assert not hits, "files citing what is not in the repo:\n" + "\n".join(hits)


def test_architecture_page_cites_nothing_outside_the_repo():
    hits = outside_references([ROOT / ARCHITECTURE])
    assert not hits, "\n".join(hits)


def test_every_markdown_link_resolves(files):
    bad = broken_markdown_links(files)
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_every_cited_docs_page_and_anchor_exists(files):
    bad = broken_docs_citations(files)
    assert not bad, "citations of docs pages that do not exist:\n" + "\n".join(bad)


def test_the_checks_find_what_they_look_for(tmp_path):
    # the slug rule on this repo's own headings
    assert github_slug("Dimensions of (27)") == "dimensions-of-27"
    assert github_slug("Fig. 3 frame") == "fig-3-frame"
    assert github_slug("The `loop` section") == "the-loop-section"
    page = tmp_path / "p.md"
    page.write_text("# Top\n## Same\n## Same\n```\n# not a heading\n```\n<a id=\"here\"></a>\n")
    assert anchors_of(page) == {"top", "same", "same-1", "here"}
    # a citation of a missing anchor, a missing page and an outside note are each reported
    assert check_target(ROOT, "docs/model.md", "torque-map") is None
    assert "no such anchor" in check_target(ROOT, "docs/model.md", "no-such-section")
    assert "no such file" in check_target(ROOT, "docs/" + "no-such-page.md", None)
    note, cite = "MODEL_" + "NOTES", "docs/" + "model.md#no-such-section"  # split: no self-match
    bad = tmp_path / "bad.py"
    bad.write_text(f"x = 1\n# see {note}.md item 1, and {cite}\n")
    assert outside_references([bad]) == [f"{bad}:2: # see {note}.md item 1, and {cite}"]
    assert broken_docs_citations([bad]) == [f"{bad}:2: {cite}: no such anchor in docs/model.md"]
    md = tmp_path / "links.md"
    md.write_text("[ok](p.md#same-1) [gone](missing.md) [self](#nowhere) `[code](ignored.md)` [web](https://x.y)\n")
    assert broken_markdown_links([md]) == [f"{md}:1: missing.md: no such file", f"{md}:1: #nowhere: no such anchor"]
