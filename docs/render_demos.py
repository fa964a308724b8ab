"""Render the demos (jupytext percent format: ``# %% [markdown]`` cells of comments, ``# %%``
cells of code) into Markdown pages of the docs, ``docs/demos/<name>.md``: the comments as
text, the code as Python blocks. ``make docs`` runs it before Sphinx.

    python3 docs/render_demos.py [DEMOS_DIR] [OUT_DIR]
"""

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def cells(text: str):
    """(kind, lines) of a percent-format script, kind "markdown" or "code"."""
    kind, body = None, []
    for line in text.splitlines():
        marker = re.match(r"^# %%( \[markdown\])?\s*$", line)
        if marker:
            if kind is not None:
                yield kind, body
            kind, body = ("markdown" if marker.group(1) else "code"), []
        elif kind is not None:
            body.append(line)
    if kind is not None:
        yield kind, body


def markdown(text: str, source: str) -> str:
    out = []
    for kind, body in cells(text):
        while body and not body[-1].strip():
            body.pop()
        if kind == "markdown":
            out += [re.sub(r"^# ?", "", line) for line in body] + [""]
        elif body:
            out += ["```python", *body, "```", ""]
    out.append(f"The script: `{source}`.")
    return "\n".join(out) + "\n"


def main(demos: pathlib.Path, target: pathlib.Path) -> None:
    target.mkdir(parents=True, exist_ok=True)
    for path in sorted(demos.glob("demo_*.py")):
        page = target / f"{path.stem}.md"
        page.write_text(markdown(path.read_text(encoding="utf-8"),
                                 f"demos/{path.name}"), encoding="utf-8")
        print(f"rendered {path.name} -> {page}")


if __name__ == "__main__":
    args = [pathlib.Path(a) for a in sys.argv[1:]]
    main(args[0] if args else ROOT / "demos", args[1] if len(args) > 1 else ROOT / "docs" / "demos")
