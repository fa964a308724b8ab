"""The steady problem's gauge conditions C^T x = 0 and the axle loads that are their multipliers
(the bordered system of ``steady.solver``).

The steady problem is invariant under motions that change nothing physical: a shift of the
wheel in the bedding's plane (the bedding is the same everywhere) and the relabelling of the
material (the null vector F w). The gauges fix them, each paired with the load that works on
its motion, so that the Schur matrix C^T (J + p C C^T)^-1 B is regular:

- 2D, and a 3D slice with plane-strain sides (u_z = 0 there): the x-displacement of the
  topmost and of the bottommost hub node; their sum is the shift along e_1 (multiplier: the
  axle force F_Z), their difference the hub's rotation (the axle moment M, about e_3);
- 3D with free sides, besides: the z-displacement of the topmost hub node, the lateral shift
  (multiplier: the lateral axle force F_L, along e_3), and the hub's mean rotations about e_1
  and e_2, int_hub (e x Y) . u dS / J_e, J_e = int_hub |e x Y|^2 dS (Y = X - c), the
  least-squares rotation of the hub (multipliers: the overturning moment M_1 that holds the
  camber, and the moment M_2 that holds the yaw, minus the self-aligning moment). M_1 and M_2
  are dead hub tractions M (e x Y) / J_e: no resultant (int_hub Y = 0), the moment M e about
  the centre. In the axle frame the hub is thereby a test rig's: it moves at v along its
  heading and is held in yaw and camber.

The shifts and the relabelling are (nearly) free, so their gauges are rows of single dofs that
are also added to J as a penalty; the rotations are resisted by the bedding and friction, and
their rows are dense (the vectors of their mean), without a penalty. A rotation measured at
single nodes would take in the hub's own deformation: the Poisson bulge of a loaded tyre moves
side nodes along the axle by ~1e-4 m, which held at zero turned the hub by ~1e-3 rad and gave
a straight-rolling tyre a lateral force of 15 % of F_N on the 1.5 cm tread mesh (measured).

The gauge nodes are chosen alike on every partition, by a key (``_key``) of which the largest
wins.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from fenics_rolling import compat, geometry

#: The gauge rows (the displacement component, the node) and the multipliers' names, in the
#: order of the bordered system's columns (``SteadyForms.load_derivatives``).
GAUGES_2D = ((0, "top"), (0, "bottom"))
GAUGES_3D = GAUGES_2D + ((2, "top"),)
LOADS_2D = ("axle_force", "moment")
LOADS_3D = LOADS_2D + ("lateral_axle_force", "overturning_axle_moment", "yaw_axle_moment")


def free_sideways(gdim: int, sides: str) -> bool:
    """Whether the wheel can move sideways: 3D with free sides (the five gauges)."""
    return gdim == 3 and sides == "free"


def _key(where: str, x, y, z, mirrored: bool):
    """The gauge node's key: the largest wins (``where``: top, bottom or front). The extreme
    coordinate, the one nearest the mid-plane of those; on a mirrored mesh a node on the
    mid-plane z = 0 first, so that the gauges keep its symmetry (elsewhere a mid-edge node may
    lie on z = 0 by chance)."""
    first, second = {"top": (y, x), "bottom": (-y, x), "front": (x, y)}[where]
    return (float(mirrored and abs(z) < 1e-12), round(first, 12), -round(abs(z), 12),
            round(z, 12), round(second, 12))


class Gauges:
    """The gauge rows of ``SteadyForms``' mixed space: ``rows``, each (owning rank, global
    index, local index) of a displacement dof of a hub node, then ``vectors`` (PETSc, the
    hub's mean rotations in 3D: ``set_vectors``)."""

    def __init__(self, forms, problem, comm: MPI.Comm):
        self.comm = comm
        rows = GAUGES_3D if forms.sideways else GAUGES_2D
        mirrored = problem.scene.mesh.mirrored
        W, msh = forms.W, problem.msh
        facets = problem.wheel.facet_tags.find(geometry.HUB)
        owned = W.dofmap.index_map.size_local
        start = W.dofmap.index_map.local_range[0]
        self.rows, self.vectors = [], []
        for component, where in rows:
            sub = W.sub(0).sub(component)
            V, _ = sub.collapse()
            dofs, dofs_x = compat.locate_dofs_sub(sub, V, msh.topology.dim - 1, facets)
            X = V.tabulate_dof_coordinates()[dofs_x]
            mask = dofs < owned
            keys = [_key(where, x, y, z, mirrored) for x, y, z in X[mask]]
            best = max(range(len(keys)), key=keys.__getitem__) if keys else None
            candidates = comm.allgather((keys[best], comm.rank) if keys else None)
            _, rank = max(c for c in candidates if c is not None)
            local = int(dofs[mask][best]) if rank == comm.rank else -1
            self.rows.append((rank, start + local if local >= 0 else -1, local))

    def set_vectors(self, vectors) -> None:
        """The dense rows (PETSc vectors): C^T v takes their dot products with v after the
        single dofs."""
        self.vectors = list(vectors)

    def __len__(self) -> int:
        return len(self.rows) + len(self.vectors)

    def point_values(self, vec) -> np.ndarray:
        """The single-dof rows' entries of a PETSc vector, on every rank."""
        values = np.zeros(len(self.rows))
        for i, (rank, _, local) in enumerate(self.rows):
            if rank == self.comm.rank:
                values[i] = vec.array_r[local]
        return self.comm.allreduce(values, op=MPI.SUM)

    def values(self, vec) -> np.ndarray:
        """C^T v: the single dofs' entries, then the dense rows' dot products, on every
        rank."""
        return np.concatenate([self.point_values(vec), [c.dot(vec) for c in self.vectors]])

    def add(self, vec, values) -> None:
        """v += C values for the single-dof rows (owned entries; the penalty's residual)."""
        for (rank, _, local), value in zip(self.rows, values):
            if rank == self.comm.rank:
                vec.array[local] += value

    def add_diagonal(self, A, value: float) -> None:
        """A += value C C^T (before A.assemble())."""
        from petsc4py import PETSc

        for rank, glob, _ in self.rows:
            if rank == self.comm.rank:
                A.setValue(glob, glob, value, addv=PETSc.InsertMode.ADD_VALUES)
