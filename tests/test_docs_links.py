"""Every relative link and image in README.md and docs/ resolves to a file of the repository.

Links in code (fenced blocks and inline spans) are not links; web addresses are not checked,
but the README has none: everything it points at lives in the repository.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]

_FENCE = re.compile(r"^\s*(```|~~~).*?^\s*\1", re.S | re.M)
_INLINE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_WEB = re.compile(r"^[a-z][a-z0-9+.-]*:", re.I)  # http:, https:, mailto:, ...


def links(text: str) -> list[str]:
    """The link targets of a markdown text, code left out."""
    text = _INLINE.sub("", _FENCE.sub("", text))
    return _LINK.findall(text)


def broken(page: Path, root: Path = ROOT) -> list[str]:
    """The targets on ``page`` that are not files or folders inside ``root``."""
    bad = []
    for target in links(page.read_text(encoding="utf-8")):
        if _WEB.match(target):
            if page.name == "README.md":
                bad.append(f"{target} (the README links only into the repository)")
            continue
        path = target.split("#", 1)[0]
        if not path:
            continue  # an anchor on the same page
        resolved = (page.parent / path).resolve()
        if not resolved.is_relative_to(root.resolve()):
            bad.append(f"{target} (outside the repository)")
        elif not resolved.exists():
            bad.append(f"{target} (no such file)")
    return bad


def test_the_link_finder_sees_links_and_images_but_not_code() -> None:
    text = "see [a](x.md) and ![b](img/y.png)\n`[c](no.md)`\n```\n[d](no2.md)\n```\n[e](z.md#part)"
    assert links(text) == ["x.md", "img/y.png", "z.md#part"]


def test_a_broken_link_is_reported(tmp_path: Path) -> None:
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    page.write_text("[here](page.md) [gone](missing.md) ![pic](nope.png) [up](../../x.md)")
    assert broken(page, root=tmp_path) == [
        "missing.md (no such file)",
        "nope.png (no such file)",
        "../../x.md (outside the repository)",
    ]


def test_the_readme_may_not_link_the_web(tmp_path: Path) -> None:
    page = tmp_path / "README.md"
    page.write_text("[site](https://example.org) [self](README.md)")
    assert broken(page, root=tmp_path) == [
        "https://example.org (the README links only into the repository)"
    ]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path) -> None:
    assert broken(page) == []
