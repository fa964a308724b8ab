"""The documentation holds together: the front page is short and links every page of docs/,
and every relative link and image in README.md and docs/*.md points to a file that exists
(``make docs`` builds the same pages with Sphinx and fails on a broken one)."""

import re

from conftest import ROOT

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
PAGES = sorted((ROOT / "docs").glob("*.md"))


def links(path):
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if not re.match(r"^(https?:|mailto:|#)", target):
            yield target.split("#", 1)[0]


def test_the_front_page_is_short_and_names_every_page():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 250
    named = set(links(ROOT / "README.md"))
    assert [p.name for p in PAGES if f"docs/{p.name}" not in named and p.name != "index.md"] == []


def test_every_relative_link_and_image_exists():
    broken = [(path.name, target) for path in [ROOT / "README.md", *PAGES]
              for target in links(path) if not (path.parent / target).exists()]
    assert broken == []
