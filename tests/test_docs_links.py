"""Every relative link and image in README.md, CHANGELOG.md and docs/*.md points at a file of the repository,
and every ``#anchor`` into a Markdown file names one of its headings (GitHub's slug rules)."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]

_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.M | re.S)
_CODE_SPAN = re.compile(r"(`+).+?\1", re.S)
_INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REF_DEF = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s.*)?$", re.M)
_HTML_REF = re.compile(r"<(?:img|a)\b[^>]*?\b(?:src|href)=\"([^\"]+)\"", re.I)
_HEADING = re.compile(r"^ {0,3}(#{1,6})\s+(.*?)\s*#*\s*$", re.M)
_EXTERNAL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.I)  # http:, https:, mailto:, ...


def _prose(text: str) -> str:
    """The text without fenced code blocks and code spans (links inside code are not links)."""
    return _CODE_SPAN.sub("", _FENCE.sub("", text))


def links(text: str) -> list[str]:
    """Every link and image target of a Markdown text: inline, reference definitions and HTML src/href."""
    prose = _prose(text)
    return [m.group(1) for rx in (_INLINE_LINK, _REF_DEF, _HTML_REF) for m in rx.finditer(prose)]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: the rendered text lower-cased, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link renders as its text
    text = re.sub(r"<[^>]+>", "", text).replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text.lower())  # \w keeps letters, digits and "_", as GitHub does
    return text.replace(" ", "-")


def anchors(text: str) -> set[str]:
    """The anchors of every heading of a Markdown text; repeated slugs get -1, -2, ... as on GitHub."""
    seen: dict[str, int] = {}
    out = set()
    for m in _HEADING.finditer(_FENCE.sub("", text)):
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def broken_links(doc: Path, root: Path = ROOT) -> list[str]:
    """The relative links of ``doc`` that name no file (or a heading its Markdown target lacks)."""
    root = root.resolve()
    text = doc.read_text(encoding="utf-8")
    problems = []
    for target in links(text):
        if _EXTERNAL.match(target):
            continue
        path_part, _, anchor = target.partition("#")
        dest = (doc.parent / unquote(path_part)).resolve() if path_part else doc
        if path_part and not (dest.is_relative_to(root) and dest.exists()):
            problems.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and dest.is_file():
            if unquote(anchor).lower() not in anchors(dest.read_text(encoding="utf-8")):
                problems.append(f"{target}: no heading #{anchor} in {dest.relative_to(root)}")
    return problems


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc):
    assert doc.is_file(), f"{doc.relative_to(ROOT)} is missing"
    problems = broken_links(doc)
    assert not problems, f"{doc.relative_to(ROOT)}: " + "; ".join(problems)


def test_the_checker_finds_broken_files_and_anchors(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "fig.png").write_bytes(b"")
    (tmp_path / "docs" / "a.md").write_text(
        "# A title\n\n## 3.1 H+ (beyond the paper)\n\n## Same\n\n## Same\n"
    )
    doc = tmp_path / "README.md"
    doc.write_text(
        "![ok](fig.png) [ok](docs/a.md#31-h-beyond-the-paper) [ok](docs/a.md#same-1) [ok](#top)\n"
        "[gone](docs/b.md) ![gone](gone.png) [bad anchor](docs/a.md#nowhere) [outside](../x.md)\n"
        "`[code](not/a/link.md)` [web](https://example.org/x.md)\n\n```\n[fenced](nor/this.md)\n```\n\n# Top\n"
    )
    assert broken_links(doc, tmp_path) == [
        "docs/b.md: no such file",
        "gone.png: no such file",
        "docs/a.md#nowhere: no heading #nowhere in docs/a.md",
        "../x.md: no such file",
    ]


@pytest.mark.parametrize(
    ("heading", "expected"),
    [
        ("## 4. The measurement model (paper section III-C, Algorithm 1)",
         "4-the-measurement-model-paper-section-iii-c-algorithm-1"),
        ("The map wrapper", "the-map-wrapper"),
        ("`uncertnav-rl`: training runs", "uncertnav-rl-training-runs"),
        ("Results: uncertainty channels for RL (beyond the paper)",
         "results-uncertainty-channels-for-rl-beyond-the-paper"),
        ("Worlds, data and networks", "worlds-data-and-networks"),
        ("uncertnav_env", "uncertnav_env"),
    ],
)  # fmt: skip
def test_slugs_follow_github(heading, expected):
    assert slug(heading.lstrip("# ")) == expected


PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "worlds" / "README.md"]
"""The pages that describe the code as it is now (CHANGELOG.md names old paths on purpose)."""


def resolves(dotted: str) -> bool:
    """Whether ``uncertnav_env.a.b.c`` names an importable module, or an attribute of one."""
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("doc", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_named_modules_and_files_exist(doc):
    text = doc.read_text()
    dotted = sorted(set(re.findall(r"uncertnav_env(?:\.[A-Za-z_]\w*)+", text)))
    paths = sorted(set(re.findall(r"uncertnav_env/[\w/]+\.py", text)))
    assert [d for d in dotted if not resolves(d)] == []
    assert [p for p in paths if not (ROOT / p).is_file()] == []


def test_the_name_check_finds_a_moved_module():
    assert resolves("uncertnav_env.world.loader.load_world") and resolves("uncertnav_env.sensing.lidar")
    assert not resolves("uncertnav_env.worldgen") and not resolves("uncertnav_env.world.loader.no_such_name")
