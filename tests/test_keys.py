"""The keys' reference (``fenics_rolling.keys``, ``fenics-rolling keys``): one source.

docs/keys.md is generated from the key declarations and the embedded default scene; these
tests fail when the page, the declarations and the default scene's comments disagree.
"""

import dataclasses
import subprocess
import sys

from conftest import ROOT, SUBPROCESS_ENV
from fenics_rolling import keys
from fenics_rolling.scene import SECTIONS, load_scene


def test_docs_keys_md_is_what_the_declarations_generate():
    """docs/keys.md equals ``keys.markdown()``; regenerate it with
    ``.venv/bin/fenics-rolling keys --out docs/keys.md``."""
    page = (ROOT / "docs" / "keys.md").read_text(encoding="utf-8")
    assert page == keys.markdown(), ("docs/keys.md is stale: run "
                                      "`fenics-rolling keys --out docs/keys.md`")


def test_every_declared_key_has_its_unit_default_and_meaning_in_the_default_scene():
    """Each declared key has a line in default.toml whose comment starts with the declared
    unit and goes on with a meaning; the default written there is the scene's default."""
    listed = keys.keys()
    declared = {(s, f.name) for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)
                if "unit" in f.metadata}
    assert {(k.section, k.name) for k in listed} == declared
    scene = load_scene()
    for k in listed:
        assert k.comment_unit == k.unit, f"{k.section}.{k.name}: {k.comment_unit} != {k.unit}"
        assert k.meaning, f"{k.section}.{k.name} has no meaning in default.toml"
        assert k.default, f"{k.section}.{k.name} has no line in default.toml"
        value = getattr(getattr(scene, k.section), k.name)
        try:
            written = float(k.default)
        except ValueError:          # a word ("auto"), a list or a string
            continue
        assert value == written, f"{k.section}.{k.name}: {value} != {written}"


def test_the_allowed_values_are_what_the_checks_refuse_beyond():
    """The 'allowed' column is the checks' own words: a value just outside a stated bound is
    refused, with that bound in the one-line message."""
    import pytest

    from fenics_rolling.scene import SceneError

    by_name = {f"{k.section}.{k.name}": k for k in keys.keys()}
    assert by_name["material.poisson_ratio"].allowed == "a number in (-1, 0.5)"
    assert by_name["mesh.degree"].allowed == "one of 1, 2"
    assert by_name["mesh.tread_size"].allowed == 'a number > 0, or "auto"'
    with pytest.raises(SceneError, match=r"in \(-1, 0.5\)"):
        load_scene(None, ["material.poisson_ratio=0.5"])
    with pytest.raises(SceneError, match="> 0"):
        load_scene(None, ["wheel.outer_radius=0"])


def test_the_command_prints_the_page_and_refuses_a_bad_out(tmp_path):
    cmd = [sys.executable, "-m", "fenics_rolling", "keys"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=SUBPROCESS_ENV)
    assert out.returncode == 0 and out.stdout == keys.markdown()
    bad = subprocess.run(cmd + ["--out", str(tmp_path / "no" / "keys.md")], capture_output=True,
                         text=True, env=SUBPROCESS_ENV)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "keys --out" in bad.stderr
