"""The meshed reference configurations against their closed-form measures.

A quadratic (order-2) mesh keeps the curved boundaries round to O(h^3) in area: the 3D tyre's
volume and the areas of its hub, tread and sides match the cylinder's to 1e-4 (measured 2e-6
at h = 0.04 m, tread 0.02 m); the physical groups are where the names say. Serial and on 2
ranks (the measures are global sums).
"""

import math

import numpy as np

import pytest
import ufl
from mpi4py import MPI

from fenics_rolling import compat, geometry

R, R_HUB, WIDTH = 0.3, 0.18, 0.2


def _integral(form) -> float:
    return compat.assemble_scalar(compat.create_form(form), MPI.COMM_WORLD)


@pytest.mark.mpi
@pytest.mark.parametrize("mirrored", [False, True])
def test_3d_tyre_measures_and_groups(mirrored):
    """Also the mirrored mesh (``mesh.mirrored``, the half z >= 0 reflected): the same
    measures, every cell positively oriented (int det J = int |det J|: the reflected cells'
    vertices are renumbered), the mass centre on the mid-plane to round-off, and every node's
    mirror image a node."""
    wheel = geometry.build_wheel_3d(MPI.COMM_WORLD, (0.0, R), R, R_HUB, WIDTH, 0.04, 2, 0.02,
                                    mirrored=mirrored)
    msh = wheel.msh
    if mirrored:
        J = ufl.JacobianDeterminant(msh)
        assert _integral(J * ufl.dx(domain=msh)) == pytest.approx(
            _integral(abs(J) * ufl.dx(domain=msh)), rel=1e-12)
        z = ufl.SpatialCoordinate(msh)[2]
        assert abs(_integral(z * ufl.dx(domain=msh))) < 1e-12 * WIDTH * math.pi * R**2 * WIDTH
        owned = msh.geometry.index_map().size_local
        points = np.vstack(MPI.COMM_WORLD.allgather(msh.geometry.x[:owned]))
        keys = {tuple(p) for p in np.round(points, 10)}
        assert all((x, y, round(-z_, 10) + 0.0) in keys for x, y, z_ in keys)
    assert msh.topology.dim == 3 and msh.geometry.dim == 3
    ds = ufl.Measure("ds", domain=msh, subdomain_data=wheel.facet_tags)
    volume = math.pi * (R**2 - R_HUB**2) * WIDTH
    assert _integral(1.0 * ufl.dx(domain=msh)) == pytest.approx(volume, rel=1e-4)
    assert _integral(1.0 * ds(geometry.HUB)) == pytest.approx(2 * math.pi * R_HUB * WIDTH,
                                                               rel=1e-4)
    assert _integral(1.0 * ds(geometry.TREAD)) == pytest.approx(2 * math.pi * R * WIDTH,
                                                                rel=1e-4)
    assert _integral(1.0 * ds(geometry.SIDES)) == pytest.approx(
        2 * math.pi * (R**2 - R_HUB**2), rel=1e-4)
    # every boundary facet is in one of the three groups
    assert _integral(1.0 * ufl.ds(domain=msh)) == pytest.approx(
        sum(_integral(1.0 * ds(tag)) for tag in (geometry.HUB, geometry.TREAD, geometry.SIDES)),
        rel=1e-12)
    # the tread is the outer cylinder: its points lie at distance R from the axle
    x = ufl.SpatialCoordinate(msh)
    r2 = (x[0] - 0.0) ** 2 + (x[1] - R) ** 2
    tread_area = _integral(1.0 * ds(geometry.TREAD))
    assert _integral(r2 * ds(geometry.TREAD)) / tread_area == pytest.approx(R**2, rel=1e-4)


@pytest.mark.mpi
def test_2d_patch_refinement_is_fine_at_the_bottom_alone():
    """``geometry.Patch``: a 3 mm zone within 6 cm of the lowest tread point on the default
    wheel (9 mm tread, 18 mm bulk). The order-2 mesh stays valid (every cell's area > 0, the
    annulus' area to 1e-6: the boundary is round to O(h^3)); the tread facets within the zone
    are at most 1.5 h_p long (gmsh meets a size field to about +-30 %), those on the upper half
    between 0.6 and 1.5 times the tread size: the refinement is where the patch stays and
    nowhere else."""
    h_p, reach, tread = 0.003, 0.06, 0.009
    wheel = geometry.build_wheel_2d(MPI.COMM_WORLD, (0.0, R), R, R_HUB, 0.018, 2, tread,
                                    geometry.Patch(h_p, reach))
    msh = wheel.msh
    assert _integral(1.0 * ufl.dx(domain=msh)) == pytest.approx(math.pi * (R**2 - R_HUB**2),
                                                                rel=1e-6)
    Q = compat.vector_space(msh, 0, family="DG", dim=3)
    q = ufl.TestFunction(Q)
    x = ufl.SpatialCoordinate(msh)
    ds = ufl.Measure("ds", domain=msh, subdomain_data=wheel.facet_tags)
    areas = compat.assemble_vector_new(compat.create_form(q[0] * ufl.dx(domain=msh)))
    owned = Q.dofmap.index_map.size_local
    cell_area = areas.array_r.reshape(-1, 3)[:owned, 0]
    assert cell_area.min() > 0.0
    facets = compat.assemble_vector_new(compat.create_form(
        ufl.inner(ufl.as_vector((1.0, x[0], x[1])), q) * ds(geometry.TREAD)))
    sums = facets.array_r.reshape(-1, 3)[:owned]
    sums = sums[sums[:, 0] > 0.0]
    length, (xm, ym) = sums[:, 0], (sums[:, 1:] / sums[:, :1]).T
    inside = np.hypot(xm, ym) < reach
    top = ym > R
    zone = np.concatenate(MPI.COMM_WORLD.allgather(length[inside]))
    upper = np.concatenate(MPI.COMM_WORLD.allgather(length[top]))
    assert len(zone) >= 2 * reach / (1.5 * h_p)
    assert zone.max() < 1.5 * h_p
    assert 0.6 * tread < upper.min() and upper.max() < 1.5 * tread
