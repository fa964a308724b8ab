"""``fenics-rolling steady`` and ``fenics-rolling stability``: one steady state (and its modes)
into an output folder.

``steady`` writes ``steady.json`` (the state's measures, ``SteadySolver.summary``, with the
scene and the timings), ``contact.csv`` (the tread facets in contact, by their means:
x - z1, y, p_n, p_t, slip, stick) and ``steady.xdmf`` (displacement, velocity in the
ground frame, contact pressure). ``stability`` also solves the quadratic eigenproblem about the
state and writes ``eigenvalues.csv`` (real, imag, frequency_hz, damping_ratio, error,
rigid_share, tolerance, status; in_band, band_max_frequency_hz, band_reached: whether the
mode lies in the disc the solve covers, the band that disc reaches and whether it reached
steady.max_frequency),
``stability.json`` (the verdict stable / unstable / marginal, each mode's Re lambda against its
error bar, ``steady.mode_errors``; the leading eigenvalue; the neutral modes,
``stability.rigid_shares``; the band covered) and ``modes.xdmf`` (the displacement part
of each mode, real and imaginary, one "time" per mode). Exit statuses as for ``run``: 2 bad
input (a folder that is not empty without --force), 3 no steady state. In 3D contact.csv
adds p_tz, slip_z and z, steady.json the lateral
force, the moments about the contact centre and the hub's multipliers (``steady.measures``),
and footprint.png draws the patch (``post.steady_footprint``).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import compat, profiling, run_folder
from fenics_rolling.runner import EXIT_BAD_INPUT, EXIT_DIVERGED, versions
from fenics_rolling.physics.friction import EXACT
from fenics_rolling.scene import scene_to_dict

#: contact.csv's columns: each tread facet in contact by its means (``SteadySolver.contact_rows``)
CONTACT_COLUMNS = ("x", "y", "p_n", "p_t", "slip", "stick")
#: and in 3D (p_t and slip along x, then along z, and the facet's z)
CONTACT_COLUMNS_3D = CONTACT_COLUMNS + ("p_tz", "slip_z", "z")


def _say(comm, message: str, stream=None) -> None:
    if comm.rank == 0:
        print(message, file=stream or sys.stdout, flush=True)


def _write_json(folder: pathlib.Path, name: str, data: dict, comm) -> None:
    if comm.rank == 0:
        (folder / name).write_text(json.dumps(data, indent=2) + "\n")


def _columns(solver) -> tuple:
    return CONTACT_COLUMNS_3D if solver.problem.gdim == 3 else CONTACT_COLUMNS


def _contact_rows(solver) -> list[dict]:
    rows = solver.contact_rows()
    if rows is None:
        return []
    return [dict(zip(_columns(solver), (*r[:5], int(r[5]), *r[6:]))) for r in rows]


def _stick_zone(rows: list[dict]) -> dict:
    """Where the sticking facets are: their x range (m, from the centre; + is ahead), and the
    half of the patch their mean lies in ("leading" or "trailing"; "none" without any)."""
    xs = [r["x"] for r in rows if r["stick"]]
    if not xs:
        return {"stick_from": None, "stick_to": None, "stick_at": "none"}
    mid = 0.5 * (max(r["x"] for r in rows) + min(r["x"] for r in rows))
    return {"stick_from": min(xs), "stick_to": max(xs),
            "stick_at": "leading" if np.mean(xs) >= mid else "trailing"}


def _contact_reach(rows) -> float:
    """How far the contact reaches from the wheel's lowest point, along x (m): the farthest
    facet in contact, by its mean position relative to the centre (0 without contact)."""
    if not rows:
        return 0.0
    return max(abs(r["x"]) for r in rows)


def _solve(scene, out, force, progress, comm, command):
    """Prepare the folder and solve the steady state: (folder, solver, summary, code)."""
    from fenics_rolling.steady.search import NoSteadyState
    from fenics_rolling.steady.solver import SteadyDiverged, SteadySolver

    try:
        folder = run_folder.prepare(out, force, comm)
    except run_folder.FolderError as err:
        _say(comm, f"fenics-rolling: {err}", sys.stderr)
        return None, None, None, EXIT_BAD_INPUT
    if scene.friction.law in EXACT:
        _say(comm, f"fenics-rolling: scene error: friction.law = '{scene.friction.law}': "
                   f"{command} needs a friction law of the slip velocity alone (the exact laws "
                   "carry a stick history that a steady state has no time for); use 'arctan' or"
                   " 'stribeck-arctan'", sys.stderr)
        return folder, None, None, EXIT_BAD_INPUT
    started = time.perf_counter()
    if progress:
        _say(comm, "fenics-rolling: meshing and compiling the forms (once per scene; with an "
                   "empty JIT cache this takes 10 to 40 s)")
    compiled = profiling.CompileCount(comm)
    solver = SteadySolver(scene, comm, progress=progress)
    setup = time.perf_counter() - started
    line = compiled.line()
    if progress:
        _say(comm, f"fenics-rolling: {line}")
    meta = {"command": command, "scene": scene_to_dict(scene), "versions": versions(),
            "processes": comm.size, "dofs": compat.global_dofs(solver.forms.W),
            "mode": scene.steady.mode}
    try:
        summary = solver.solve(scene.steady)
        summary["converged"] = True
    except (NoSteadyState, SteadyDiverged, PETSc.Error) as err:
        if isinstance(err, PETSc.Error):       # a factorisation that failed (a zero pivot)
            err = f"steady: the linear solve failed (PETSc error {err.ierr})"
        _say(comm, f"fenics-rolling: {err}", sys.stderr)
        meta.update(converged=False, error=str(err))
        _write_json(folder, "steady.json", meta, comm)
        return folder, solver, None, EXIT_DIVERGED
    rows = _contact_rows(solver)
    summary.update(comm.bcast(_stick_zone(rows) if comm.rank == 0 else None, root=0))
    reach = comm.bcast(_contact_reach(rows) if comm.rank == 0 else None, root=0)
    summary["contact_reach"] = reach
    me = scene.mesh
    if me.patch and reach > me.patch_distance:
        summary["warning"] = (f"the contact reaches {reach:.4g} m from the lowest tread point, "
                              f"beyond the fine zone (mesh.patch_distance = "
                              f"{me.patch_distance:.4g} m): give a larger mesh.patch_distance")
    given = scene.loads.axle_force
    summary["scene_axle_force"] = given
    if abs(given + summary["tangential_force"]) > 1e-3 * solver.problem.force_scale:
        unit = "N" if scene.mesh.dim == 3 else "N/m"
        summary["note"] = (f"a steady state needs loads.axle_force = {summary['axle_force']:.6g}"
                           f" {unit} (= -F_T); with the scene's {given:.6g} the wheel accelerates "
                           f"at {(given + summary['tangential_force']) / solver.problem.wheel_mass:.4g}"
                           " m/s^2")
    summary["timings"] = {"setup": setup, "solve": time.perf_counter() - started - setup}
    meta.update(summary)
    _write_json(folder, "steady.json", meta, comm)
    if comm.rank == 0:
        run_folder.write_csv(folder / "contact.csv", rows, _columns(solver))
        if solver.problem.gdim == 3:
            from fenics_rolling.post import steady_footprint

            steady_footprint.draw(rows, folder / "footprint.png", _footprint_title(summary))
    p = solver.problem
    p.update_pressure()
    with compat.open_xdmf(comm, str(folder / "steady.xdmf")) as xdmf:
        xdmf.write_mesh(p.msh)
        for f in (p.u_n, p.v_n, p.pressure):
            xdmf.write_function(f, 0.0)
    if progress:
        _say(comm, f"fenics-rolling: steady state at v = {summary['speed']:.4g} m/s, omega = "
                   f"{summary['angular_velocity']:.6g} rad/s: slip ratio "
                   f"{summary['slip_ratio']:.4e}, M = {summary['moment']:.6g}, F_T = "
                   f"{summary['tangential_force']:.6g}, F_N = {summary['normal_force']:.6g}"
                   f"{_lateral_line(summary)} ({summary['newton_iterations']} Newton iterations, "
                   f"{summary['timings']['solve']:.1f} s); results in {folder}/")
        if "note" in summary:
            _say(comm, f"fenics-rolling: note: {summary['note']}")
    if "warning" in summary:
        _say(comm, f"fenics-rolling: warning: {summary['warning']}", sys.stderr)
    return folder, solver, meta, 0


def _lateral_line(summary: dict) -> str:
    """3D: the slip angle, the camber, ISO's F_y (minus the lateral force along t) and M_z,
    and M_x."""
    if "lateral_force" not in summary:
        return ""
    return (f", slip angle {summary['slip_angle']:.4g} rad, camber {summary['camber']:.4g} rad:"
            f" F_y = {-summary['lateral_force']:.6g}"
            f", M_z = {summary['aligning_moment']:.4g}, M_x = "
            f"{summary['overturning_moment']:.4g} (ISO axes)")


def _footprint_title(summary: dict) -> str:
    return (f"steady footprint: v = {summary['speed']:.3g} m/s, slip angle "
            f"{summary['slip_angle']:.4g} rad, slip ratio {summary['slip_ratio']:.3e}; "
            f"F_z = {summary['normal_force']:.4g} N, F_y = {-summary['lateral_force']:.4g} N")


def steady(scene, out: str, *, force: bool = False, progress: bool = True,
           scene_source: str = "", comm=None) -> int:
    """The steady state of the scene's ``[steady]`` section into ``out``; the exit status."""
    comm = MPI.COMM_WORLD if comm is None else comm
    return _solve(scene, out, force, progress, comm, "steady")[3]


def stability(scene, out: str, *, force: bool = False, progress: bool = True,
              scene_source: str = "", comm=None) -> int:
    """The steady state and its modes: at least ``steady.modes`` nearest the slow end of the
    spectrum, and every one in the band up to ``steady.max_frequency``."""
    from fenics_rolling.steady import stability as stab

    comm = MPI.COMM_WORLD if comm is None else comm
    folder, solver, meta, code = _solve(scene, out, force, progress, comm, "stability")
    if code:
        return code
    started = time.perf_counter()
    if progress:
        _say(comm, f"fenics-rolling: stability: at least {scene.steady.modes} modes nearest the "
                   f"slow end of the spectrum, the band up to {scene.steady.max_frequency:g} Hz "
                   "(SLEPc, shift-and-invert) ...")
    try:
        modal, shares, rigid = stab.spectrum(
            solver, scene.steady.modes, max_frequency=scene.steady.max_frequency,
            stabilisation=scene.steady.stabilisation_check)
    except (RuntimeError, PETSc.Error) as err:      # too few converged, a failed factorisation
        message = f"stability: the eigen-solve failed: {str(err).splitlines()[0]}"
        _say(comm, f"fenics-rolling: {message}", sys.stderr)
        _write_json(folder, "stability.json", {"converged": False, "error": message,
                                               "steady": meta}, comm)
        return EXIT_DIVERGED
    rows = [stab.describe(e, share) for e, share in zip(modal, shares)]
    result = {**stab.verdict(modal, shares), "modes": len(modal), "rigid_eigenvalues": len(rigid),
              "target": stab.default_target(solver),
              "timings": {"eigen": time.perf_counter() - started}, "steady": meta}
    _write_json(folder, "stability.json", result, comm)
    if comm.rank == 0:
        run_folder.write_csv(folder / "eigenvalues.csv", rows, list(rows[0]) if rows else ())
    _write_modes(folder, solver, modal, comm)
    if progress:
        _say(comm, f"fenics-rolling: {verdict_line(result)}; {len(modal)} modes in "
                   f"{folder}/eigenvalues.csv")
    return 0


def verdict_line(result: dict) -> str:
    """The verdict, its leading eigenvalue with its error bar, and the band it covers."""
    from fenics_rolling.steady.stability import NEUTRAL_SHARE

    lead, band = result["leading_eigenvalue"], result["band"]
    word = result["verdict"].upper() if result["verdict"] == "unstable" else result["verdict"]
    if lead is None:
        return f"{word}: no elastic mode found"
    neutral = ", a neutral motion" if lead["rigid_share"] >= NEUTRAL_SHARE else ""
    if band["requested_hz"] > 0:
        reached = (f"steady.max_frequency = {band['requested_hz']:.4g} Hz reached"
                   if band["reached"] else
                   f"steady.max_frequency = {band['requested_hz']:.4g} Hz NOT reached")
        reached = f"; {reached}, {band['modes_in_band']} modes up to it"
    else:
        reached = ""
    check = result.get("stabilisation_check", "off")
    if check == "failed":
        bar = (" (without the upwinding's share: Newton at half the upwinding did not "
               "converge)")
    elif check != "off" and math.isnan(lead["stabilisation"]):
        bar = " (without the upwinding's share: no match at half the upwinding)"
    elif check != "off":
        bar = f" (upwinding {lead['stabilisation']:.2g} of it)"
    else:
        bar = ""
    return (f"{word}: leading eigenvalue {lead['real']:.4g} +- {lead['tolerance']:.2g}{bar} "
            f"{lead['imag']:+.5g}i 1/s ({lead['frequency_hz']:.4g} Hz, damping ratio "
            f"{lead['damping_ratio']:.3g}, {lead['status']}{neutral}); "
            f"the band 0 to {band['max_frequency_hz']:.4g} Hz covered (every eigenvalue within "
            f"{band['radius']:.4g} 1/s of the shift {band['target']:.4g} 1/s, "
            f"{band['solves']} eigen-solve{'s' if band['solves'] > 1 else ''}){reached}")


def _write_modes(folder, solver, modal, comm) -> None:
    """The displacement part of each mode (real and imaginary) into modes.xdmf, mode k at
    "time" k, each scaled to a unit largest displacement."""
    from fenics_rolling.steady.stability import displacement_part

    p = solver.problem
    re = compat.fem.Function(p.V, name="mode_real")
    im = compat.fem.Function(p.V, name="mode_imag")
    with compat.open_xdmf(comm, str(folder / "modes.xdmf")) as xdmf:
        xdmf.write_mesh(p.msh)
        for k, e in enumerate(modal):
            for vec, target in ((e.real, re), (e.imag, im)):
                displacement_part(solver, vec, target)
            scale = comm.allreduce(max(np.abs(re.x.array).max(initial=0.0),
                                       np.abs(im.x.array).max(initial=0.0)), op=MPI.MAX)
            for target in (re, im):
                target.x.array[:] /= scale if scale > 0 else 1.0
                xdmf.write_function(target, float(k))
