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
    # every section's every field is a declared key (keys() reads those with a unit)
    assert sum(len(dataclasses.fields(cls)) for cls in SECTIONS.values()) == len(listed)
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


def _outside(allowed: str):
    """Values just outside the range an 'allowed' text states, and the words the refusal
    must carry: "> 0" -> 0, ">= 0" -> -1e-9, "in (-1, 0.5)" -> -1 and 0.5, "one of ..." -> a
    value of none of them; [] where the text states no bound ("a number", a list)."""
    import re

    range_ = re.match(r"^a number (>=|>|<=|<) (\S+?)(,|$)", allowed)
    if range_:
        sign, bound = range_.group(1), float(range_.group(2))
        step = {">": 0.0, ">=": -1e-9, "<": 0.0, "<=": 1e-9}[sign] * max(abs(bound), 1.0)
        return [(bound + step, f"{sign} ")]
    interval = re.match(r"^a number in ([\[(])(\S+), (\S+?)([\])])", allowed)
    if interval:
        low, high = float(interval.group(2)), float(interval.group(3))
        out = [low if interval.group(1) == "(" else low - 1e-9 * max(abs(low), 1.0),
               high if interval.group(4) == ")" else high + 1e-9 * max(abs(high), 1.0)]
        return [(value, "must be in ") for value in out]
    if allowed.startswith("one of "):
        return [("not-one-of-them", "must be")]
    return []


def test_the_allowed_values_are_what_the_checks_refuse_beyond():
    """The 'allowed' column is the checks' own words, for every key: a value just outside a
    stated bound, or one of none of the stated choices, is refused with one line naming the
    key; every default that is a word ("auto", "none") is among the allowed values."""
    import pytest

    from fenics_rolling.scene import SceneError

    by_name = {f"{k.section}.{k.name}": k for k in keys.keys()}
    assert by_name["material.poisson_ratio"].allowed == "a number in (-1, 0.5)"
    assert by_name["mesh.degree"].allowed == "one of 1, 2"
    assert by_name["mesh.tread_size"].allowed == 'a number > 0, or "auto"'
    checked = 0
    for name, key in by_name.items():
        if key.default.startswith('"') and key.default.strip('"') in ("auto", "none"):
            assert key.default in key.allowed, (name, key.default, key.allowed)
        for value, words in _outside(key.allowed):
            text = value if isinstance(value, str) else repr(value)
            with pytest.raises(SceneError) as err:
                load_scene(None, [f"{name}={text}"])
            assert name in str(err.value) and words in str(err.value), (name, str(err.value))
            checked += 1
    assert checked >= 40          # the numbers with a bound and the choices: most keys


def test_the_command_prints_the_page_and_refuses_a_bad_out(tmp_path):
    cmd = [sys.executable, "-m", "fenics_rolling", "keys"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=SUBPROCESS_ENV)
    assert out.returncode == 0 and out.stdout == keys.markdown()
    bad = subprocess.run(cmd + ["--out", str(tmp_path / "no" / "keys.md")], capture_output=True,
                         text=True, env=SUBPROCESS_ENV)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "keys --out" in bad.stderr
