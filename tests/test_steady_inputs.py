"""``fenics-rolling steady`` and ``stability`` on every input the scene allows: a result, or one
line and exit status 2 (bad input) or 3 (no steady state), never a traceback; the wheel at rest
included (``fenics_rolling.steady``).

Each test is one CLI run (a subprocess, as a user runs it) on the suite's coarse mesh.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest

from conftest import COARSE, ROOT, SUBPROCESS_ENV
from fenics_rolling.physics.contact import rigid_winkler_half_width
from fenics_rolling.scene import load_scene

#: At rest: no speed, no spin.
AT_REST = ["steady.speed=0", "steady.angular_velocity=0"]


def cli(tmp_path, command, overrides, name="out"):
    """(exit status, stdout lines, stderr lines, the output folder) of one CLI run."""
    out = tmp_path / name
    sets = [f"--set={o}" for o in overrides]
    done = subprocess.run([sys.executable, "-m", "fenics_rolling", command, "--out", str(out),
                           *sets], env=SUBPROCESS_ENV, cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    return done.returncode, done.stdout.splitlines(), done.stderr.splitlines(), out


def library_noise(lines):
    """stderr without the JIT compiler's lines (FFCx's INFO and gcc's warnings on a first
    compile, which a warm cache does not print): what the command itself said."""
    return [line for line in lines if line.startswith("fenics-rolling")]


def eigenvalues(folder):
    with open(folder / "eigenvalues.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def test_the_default_wheel_at_rest_is_stable(tmp_path):
    """The issue's command: stability at rest (Omega = v = 0) with friction. At rest no power
    enters the linearised wheel (the friction is a dashpot on the patch, Kelvin-Voigt damps, the
    bedding and the weight are conservative), so no mode may grow: the verdict is "stable" and
    every mode's Re lambda is at most its error bar. Once the relabelling generator was
    Omega F w, zero at rest, and the rigid share's Gram matrix was singular (a traceback)."""
    code, out, err, folder = cli(tmp_path, "stability", COARSE + AT_REST + ["steady.modes=6"])
    assert code == 0, err
    assert not any("Traceback" in line for line in err) and library_noise(err) == []
    assert out[-1].startswith("fenics-rolling: stable"), out
    result = json.loads((folder / "stability.json").read_text())
    assert result["stable"]
    for row in eigenvalues(folder):
        if row["rigid_share"] < 0.99:
            assert row["real"] < 0.0, row


def test_a_stiff_wheel_at_rest_bounces_at_the_winkler_rate(tmp_path):
    """Frictionless and undamped at rest, a wheel 1000 times stiffer than the tyre bounces on its bedding as
    a rigid cylinder: omega^2 = k 2a / m, 2a the contact width of the rigid cylinder under the
    weight (the bedding's stiffness dF_N/d(sink) = k 2a; 26.76 Hz here). The wheel's own
    compliance in series lowers it (measured 0.6 % on the 1 cm tread at E = 5e9 Pa, 3.3 % at
    5e8): within 1.5 %, and not above. The neutral motions at rest (the shift and the wheel
    turning in place) do not count against steady.modes. (Undamped: Kelvin-Voigt on so stiff a
    wheel puts real eigenvalues at -1/tau near the target and the eigen-solve took 90 s.)"""
    overrides = COARSE + AT_REST + ["mesh.tread_size=0.01", "friction.law=none",
                                    "material.young_modulus=5e9", "material.retardation_time=0",
                                    "steady.modes=2"]
    code, out, err, folder = cli(tmp_path, "stability", overrides)
    assert code == 0, err
    scene = load_scene(None, overrides)
    steady = json.loads((folder / "steady.json").read_text())
    mass = scene.material.density * math.pi * (scene.wheel.outer_radius**2
                                               - scene.wheel.hub_radius**2) + scene.loads.axle_mass
    weight = steady["normal_force"]
    a = rigid_winkler_half_width(weight, scene.wheel.outer_radius, scene.bedding.modulus)
    bounce = math.sqrt(2.0 * a * scene.bedding.modulus / mass) / (2.0 * math.pi)
    rows = [r for r in eigenvalues(folder) if r["rigid_share"] < 0.99 and r["frequency_hz"] > 0]
    lowest = min(r["frequency_hz"] for r in rows)
    assert 0.985 * bounce <= lowest <= bounce, (lowest, bounce)
