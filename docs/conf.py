"""Sphinx configuration of fenics_rolling's docs: Markdown pages (MyST), built by ``make docs``
with Debian's python3-sphinx and python3-myst-parser."""

project = "fenics_rolling"
author = "the fenics_rolling developers"
extensions = ["myst_parser"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
html_theme = "alabaster"
html_static_path = []
suppress_warnings = []
