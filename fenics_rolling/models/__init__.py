"""The bulk models of the wheel, by ``model.kind``, composed onto one ``RollingProblem``.

- ``nonlinear.NonlinearModel``: Eq. (5) with the full F of Eq. (7) (total Lagrangian);
- ``linear.LinearModel`` with ``frames.GlobalFrame``: ``"linear"``, Eq. (8) literally;
- ``linear.LinearModel`` with ``frames.CorotationalFrame``: ``"linear-corotational"``, Eq. (8)
  in the frame of the rigid motion of Eq. (6).

``create_problem`` is the one place that builds a scene's mesh, problem and model.
"""

from __future__ import annotations

from mpi4py import MPI

from fenics_rolling import geometry, profiling
from fenics_rolling.models.frames import CorotationalFrame, GlobalFrame
from fenics_rolling.models.linear import LinearModel
from fenics_rolling.models.nonlinear import NonlinearModel
from fenics_rolling.problem import RollingProblem
from fenics_rolling.scene import PATCH_GROWTH


def build_wheel(scene, comm: MPI.Comm) -> geometry.WheelMesh:
    """The scene's wheel mesh (2D annulus or 3D tyre), built on rank 0 and distributed."""
    w, me = scene.wheel, scene.mesh
    with profiling.timer("mesh"):
        if me.dim == 3:
            return geometry.build_wheel_3d(comm, scene.reference_centre, w.outer_radius,
                                           w.hub_radius, w.width, me.size, me.degree,
                                           me.tread_size, me.mirrored)
        patch = (geometry.Patch(me.patch_size, me.patch_distance, PATCH_GROWTH) if me.patch
                 else None)
        return geometry.build_wheel_2d(comm, scene.reference_centre, w.outer_radius,
                                       w.hub_radius, me.size, me.degree, me.tread_size, patch)


def create_model(problem: RollingProblem):
    """The bulk model of the problem's scene."""
    kind = problem.scene.model.kind
    if kind == "nonlinear":
        return NonlinearModel(problem)
    frame = CorotationalFrame(problem) if kind == "linear-corotational" else GlobalFrame(problem)
    return LinearModel(problem, frame)


def create_problem(scene, comm: MPI.Comm = MPI.COMM_WORLD) -> RollingProblem:
    """Mesh, problem and model of a scene."""
    problem = RollingProblem(scene, build_wheel(scene, comm), comm)
    problem.model = create_model(problem)
    return problem
