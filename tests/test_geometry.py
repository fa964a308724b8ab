"""The meshed reference configurations against their closed-form measures.

A quadratic (order-2) mesh keeps the curved boundaries round to O(h^3) in area: the 3D tyre's
volume and the areas of its hub, tread and sides match the cylinder's to 1e-4 (measured 2e-6
at h = 0.04 m, tread 0.02 m); the physical groups are where the names say. Serial and on 2
ranks (the measures are global sums).
"""

import math

import pytest
import ufl
from mpi4py import MPI

from fenics_rolling import compat, geometry

R, R_HUB, WIDTH = 0.3, 0.18, 0.2


def _integral(form) -> float:
    return compat.assemble_scalar(compat.create_form(form), MPI.COMM_WORLD)


@pytest.mark.mpi
def test_3d_tyre_measures_and_groups():
    wheel = geometry.build_wheel_3d(MPI.COMM_WORLD, (0.0, R), R, R_HUB, WIDTH, 0.04, 2, 0.02)
    msh = wheel.msh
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
