"""The summary of a run for run.json: sizes, Newton statistics, timings and key results."""

from __future__ import annotations

import resource

from mpi4py import MPI


def summarise(sim) -> dict:
    """The numbers of a ``Simulation`` (run or stopped) for run.json. Collective (the profile
    and the memory are the largest rank's)."""
    st = sim.stats
    steps = max(st["steps"], 1)
    # the timings are this process's: a resumed run's steps before its checkpoint were timed
    # by the run it continues
    timed = max(st["steps"] - (sim.resumes[-1]["step"] if sim.resumes else 0), 1)
    drive = [r for r in sim.rows if r["phase"] == "drive"]
    last = sim.rows[-1] if sim.rows else {}
    profile = sim.profile.report(timed)
    seconds = {name: entry["seconds"] for name, entry in profile.items()}
    assembly = seconds["residual assembly"] + seconds["jacobian assembly"]
    solver = assembly + seconds["factorisation"] + seconds["solve"]
    validity = sim.validity
    return {
        "status": sim.status,
        "message": sim.message,
        "processes": sim.comm.size,
        "dofs": sim.problem.num_dofs,
        "wheel_mass": sim.problem.wheel_mass,
        "total_weight": sim.weight,
        "settle_damping": sim.damping.value,
        "settle_force_imbalance": sim.settle_imbalance,
        "model": sim.scene.model.kind,
        "warnings": sim.warnings,
        "step_control": sim.step_limit.summary(),
        "resumed": list(sim.resumes),
        "validity_angle": validity.angle,
        "validity": dict(validity.angles),
        "spurious_rotation_stiffness": validity.spurious_stiffness,
        "matrix_assemblies": sim.problem.matrix_assemblies,
        "factorisations": getattr(sim.solver, "factorisations", None),
        "newton_fallbacks": getattr(sim.solver, "fallbacks", None),
        "snes_type": sim.solver.type,
        "newton": {
            "steps": st["steps"],
            "iterations": st["newton_iterations"],
            "mean_iterations_per_step": st["newton_iterations"] / steps,
            "max_iterations": st["max_newton_iterations"],
            "retried_steps": st["retries"],
            "failed_solves": st["failed_solves"],
            "snes_reasons": {str(k): v for k, v in sorted(sim.solver.reasons.items())},
        },
        # the sections of the profile (s, largest rank) and the solver's cost per step
        "timings": {
            "mesh": seconds["mesh"],
            "jit_and_setup": seconds["jit"],
            "assembly": assembly,
            "factorisation": seconds["factorisation"],
            "solve": seconds["solve"],
            "output": seconds["output"],
            "total": seconds["total"],
            "timed_steps": timed,
            "per_step": solver / timed,
            "wall_per_step": seconds["total"] / timed,
        },
        "profile": profile,
        # peak resident memory of the largest rank (MB; Linux reports ru_maxrss in kB)
        "max_rss_mb_per_rank": sim.comm.allreduce(
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX),
        "final": {
            "t": last.get("t"), "speed": last.get("v1"), "omega": last.get("omega"),
            "slip_velocity": last.get("slip_velocity"),
            "slip_ratio": last.get("slip_ratio"),
            "energy_residual": last.get("energy_residual"),
            "drive_work": (last.get("external_work", 0.0) - drive[0]["external_work"])
            if drive else 0.0,
        },
    }
