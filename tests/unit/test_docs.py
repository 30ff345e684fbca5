"""The README and docs/*.md say only what exists.

Every relative link and image resolves to a file (and a #fragment into a markdown page to one of
its headings), every `make <target>` they name is a target of the Makefile it runs, every
`rosrun <pkg> <exe>` is a node in catkin_ws/src/<pkg>/nodes/, and the README stays short. Plain
text parsing: no ROS, no network.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [README, *DOCS]
# Checked for links too: they link into the docs, and the docs into them.
LINKED = [*PAGES, ROOT / "arduino" / "README.md", ROOT / "bags" / "README.md"]
NODES = ROOT / "catkin_ws" / "src"
MAX_README_LINES = 300

FENCED = re.compile(r"^[ \t]*(`{3,}|~{3,})[^\n]*\n.*?^[ \t]*\1[ \t]*$", re.M | re.S)
INLINE_CODE = re.compile(r"(`+)((?:(?!\n[ \t]*\n).)+?)\1(?!`)", re.S)
HTML_COMMENT = re.compile(r"<!--.*?-->", re.S)
# [text](target "title") and ![alt](target); the text may hold one level of brackets.
INLINE_LINK = re.compile(
    r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^)\s]+)(?:\s+(?:\"[^\"]*\"|'[^']*'))?\s*\)"
)
REFERENCE_LINK = re.compile(r"^[ \t]{0,3}\[[^\]]+\]:[ \t]*(<[^>]*>|\S+)", re.M)
HTML_LINK = re.compile(r"<(?:a|img|source)\b[^>]*?\b(?:href|src)\s*=\s*[\"']([^\"']+)[\"']", re.I)
HTML_ANCHOR = re.compile(r"<[^>]+\b(?:id|name)\s*=\s*[\"']([^\"']+)[\"']", re.I)
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")
HEADING = re.compile(r"^[ \t]{0,3}(#{1,6})[ \t]+(.+?)[ \t#]*$", re.M)
MAKE = re.compile(r"(?<![\w./-])make[ \t]+([^\n]*)")
ROSRUN = re.compile(r"(?<![\w./-])rosrun\s+([A-Za-z0-9_]+)\s+([A-Za-z0-9_.-]+)")
TARGET_LINE = re.compile(r"^([A-Za-z0-9_][A-Za-z0-9_.-]*)[ \t]*:(?!=)", re.M)
SHELL_END = {";", "&&", "||", "|", "&", ")", ">", ">>", "<"}


# --- splitting a page into prose and code -------------------------------------------------


def split_code(text: str) -> tuple[str, list[str]]:
    """(the prose, with code and comments taken out, and the code snippets: fenced blocks and
    inline spans). Links inside code are not links; commands are only looked for in code."""
    code: list[str] = []

    def keep(match: re.Match, placeholder: str) -> str:
        code.append(match.group(0).strip("`~"))
        return placeholder

    text = HTML_COMMENT.sub("", text)
    text = FENCED.sub(lambda m: keep(m, "\n"), text)
    text = INLINE_CODE.sub(lambda m: keep(m, "CODE"), text)
    return text, code


# --- links ------------------------------------------------------------------------------------


def link_targets(text: str) -> list[str]:
    """Every link and image target in a markdown text, as written."""
    prose, _ = split_code(text)
    found = [m.group(1) for m in INLINE_LINK.finditer(prose)]
    found += [m.group(1) for m in REFERENCE_LINK.finditer(prose)]
    found += [m.group(1) for m in HTML_LINK.finditer(prose)]
    return [t[1:-1] if t.startswith("<") and t.endswith(">") else t for t in found]


def is_external(target: str) -> bool:
    return bool(SCHEME.match(target)) or target.startswith("//")


def resolve(page: Path, target: str) -> tuple[Path | None, str]:
    """(the file a relative link points at, or None for an external link or a pure #anchor;
    the fragment, "" when there is none)."""
    if is_external(target):
        return None, ""
    path, _, fragment = target.partition("#")
    path = unquote(path.partition("?")[0])
    if not path:
        return None, fragment
    base = ROOT if path.startswith("/") else page.parent
    return (base / path.lstrip("/")).resolve(), fragment


def broken_links(page: Path, text: str) -> list[str]:
    """The relative links and images of ``text`` (written in ``page``) whose file is missing."""
    bad = []
    for target in link_targets(text):
        path, _ = resolve(page, target)
        if path is not None and not path.exists():
            bad.append(target)
    return bad


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: its text without markup, lower case, punctuation other
    than - and _ dropped, spaces as hyphens."""
    text = INLINE_LINK.sub(lambda m: re.sub(r"^!?\[|\]\(.*$", "", m.group(0)), heading)
    text = text.replace("`", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(text: str) -> set[str]:
    """The #fragments a markdown page answers to: its headings' slugs (a repeated heading gets
    -1, -2, ... as on GitHub) and explicit HTML ids."""
    without_code = FENCED.sub("\n", HTML_COMMENT.sub("", text))
    seen: dict[str, int] = {}
    found = set(HTML_ANCHOR.findall(without_code))
    for match in HEADING.finditer(without_code):
        base = slug(match.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        found.add(base if n == 0 else f"{base}-{n}")
    return found


def broken_anchors(page: Path, text: str) -> list[str]:
    """Links of ``text`` whose #fragment names no heading of the markdown page they point at
    (``page`` itself for a pure #anchor). Fragments into other kinds of file are not checked."""
    bad = []
    for target in link_targets(text):
        if is_external(target) or "#" not in target:
            continue
        path, fragment = resolve(page, target)
        path = path or page
        if path.suffix != ".md" or not path.is_file() or not fragment:
            continue
        body = text if path == page.resolve() else path.read_text(encoding="utf-8")
        if unquote(fragment).lower() not in anchors(body):
            bad.append(target)
    return bad


# --- make targets and rosrun nodes ------------------------------------------------------------


def makefile_targets(makefile: Path) -> set[str]:
    """The ``name:`` lines of a Makefile (not ``name := value``, not .PHONY and the like)."""
    text = makefile.read_text(encoding="utf-8")
    return {name for name in TARGET_LINE.findall(text) if not name.startswith(".")}


def make_invocations(code: str) -> list[tuple[str, list[str]]]:
    """(the directory of the Makefile, the targets) of every ``make ...`` in a code snippet,
    relative to the repository; ``-C dir`` and ``--directory=dir`` pick another Makefile."""
    found = []
    for match in MAKE.finditer(code):
        rest = match.group(1).split("#", 1)[0]
        try:
            words = shlex.split(rest)
        except ValueError:  # an unbalanced quote: the snippet goes on past this line
            words = rest.split()
        directory, targets = ".", []
        i = 0
        while i < len(words):
            word = words[i]
            if word in SHELL_END or word.startswith(("`", "$(")):
                break
            if word == "-C" and i + 1 < len(words):
                directory, i = words[i + 1], i + 2
                continue
            if word.startswith("-C") and len(word) > 2:
                directory = word[2:]
            elif word.startswith("--directory="):
                directory = word.split("=", 1)[1]
            elif word.startswith("-") or "=" in word:
                pass  # an option or a VARIABLE=value
            else:
                targets.append(word.rstrip(".,:;)"))
            i += 1
        found.append((directory, targets))
    return found


def unknown_make_targets(text: str) -> list[str]:
    """Every ``make <target>`` in the code of ``text`` that its Makefile does not define."""
    _, code = split_code(text)
    bad = []
    for snippet in code:
        for directory, targets in make_invocations(snippet):
            makefile = ROOT / directory / "Makefile"
            if not makefile.is_file():
                bad.append(f"make -C {directory}: no Makefile there")
                continue
            known = makefile_targets(makefile)
            bad += [f"make -C {directory} {t}" for t in targets if t not in known]
    return bad


def missing_nodes(text: str) -> list[str]:
    """Every ``rosrun <pkg> <exe>`` in the code of ``text`` that is not a file
    catkin_ws/src/<pkg>/nodes/<exe>."""
    _, code = split_code(text)
    return [
        f"rosrun {pkg} {exe}"
        for snippet in code
        for pkg, exe in ROSRUN.findall(snippet)
        if not (NODES / pkg / "nodes" / exe).is_file()
    ]


# --- the tests --------------------------------------------------------------------------------


def _id(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_the_docs_exist() -> None:
    assert README.is_file()
    assert DOCS, "docs/*.md: no pages"


def test_readme_is_short() -> None:
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines, at most {MAX_README_LINES}"


def test_every_docs_page_is_linked_from_the_readme() -> None:
    linked = {resolve(README, t)[0] for t in link_targets(README.read_text(encoding="utf-8"))}
    assert [_id(p) for p in DOCS if p.resolve() not in linked] == []


@pytest.mark.parametrize("page", LINKED, ids=_id)
def test_relative_links_and_images_resolve(page: Path) -> None:
    assert broken_links(page, page.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("page", LINKED, ids=_id)
def test_anchors_into_markdown_pages_exist(page: Path) -> None:
    assert broken_anchors(page, page.read_text(encoding="utf-8")) == []


def test_the_makefile_targets_are_parsed() -> None:
    targets = makefile_targets(ROOT / "Makefile")
    assert {"demo", "test", "setup", "help"} <= targets
    assert not {"SHELL", "ENV", ".PHONY"} & targets


@pytest.mark.parametrize("page", PAGES, ids=_id)
def test_every_make_target_named_exists(page: Path) -> None:
    assert unknown_make_targets(page.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("page", PAGES, ids=_id)
def test_every_rosrun_node_named_exists(page: Path) -> None:
    assert missing_nodes(page.read_text(encoding="utf-8")) == []


def test_the_checks_catch_what_they_should() -> None:
    """The helpers find a broken link, anchor, target and node, and let the good ones pass."""
    page = ROOT / "docs" / "example.md"
    text = (
        "See [results](results.md), ![a plot](no_such_plot.png), [the web](https://example.org/x),\n"
        "[mail](mailto:a@b.c), [here](#top), [the wiring](../arduino/README.md#wiring),\n"
        "[a lost section](../arduino/README.md#no-such-section), [gone](missing.md#x),\n"
        "`[not a link](nowhere.md)`.\n\n"
        "```sh\nmake demo    # fine\nmake -C arduino upload PORT=/dev/ttyACM0\n"
        "FAULTS='--invert-motor left' make no-such-target\nmake -C arduino flash\n"
        "rosrun navbot selftest _port:=/dev/ttyACM0\nrosrun navbot no_such_node\n```\n"
        "And `make follow-sim SCENARIOS=crossing`, `make bogus`; prose may make sense.\n"
    )
    assert broken_links(page, text) == ["no_such_plot.png", "missing.md#x"]
    assert broken_anchors(page, text) == ["../arduino/README.md#no-such-section"]
    assert unknown_make_targets(text) == [
        "make -C . no-such-target",
        "make -C arduino flash",
        "make -C . bogus",
    ]
    assert missing_nodes(text) == ["rosrun navbot no_such_node"]
    assert slug("The `people_and_distance` node") == "the-people_and_distance-node"
    assert slug("Distance (paper Table 2, Figures 7-9)") == "distance-paper-table-2-figures-7-9"
