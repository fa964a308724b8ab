"""The wheel's reference configuration Omega: a gmsh annulus, built on rank 0 and distributed.

The mesh is the reference configuration of the total-Lagrangian formulation: it never moves.
Its tags are defined once here and used everywhere else by name.
"""

from __future__ import annotations

import dataclasses

import gmsh
import numpy as np
from mpi4py import MPI

from fenics_rolling import compat

#: Physical tag of the wheel's surface (2D) or volume (3D), and of its boundary: the hub and the
#: tread (curves in 2D, cylindrical surfaces in 3D) and, in 3D, the two flat sides.
WHEEL = 1
HUB = 1
TREAD = 2
SIDES = 3


@dataclasses.dataclass(frozen=True)
class WheelMesh:
    """The distributed reference mesh and its facet tags (``HUB``, ``TREAD``)."""

    msh: object
    facet_tags: object
    centre: tuple[float, float]
    outer_radius: float
    hub_radius: float


def _depth(centre, outer_radius) -> str:
    """gmsh MathEval expression of the depth below the tread, R - |x - c| (m)."""
    return f"({outer_radius}-Sqrt((x-({centre[0]}))^2+(y-({centre[1]}))^2))"


@dataclasses.dataclass(frozen=True)
class Patch:
    """A finer zone at the bottom of the reference mesh, where the contact patch of steady
    rolling stays (the axle frame does not turn; ``steady`` only).

    Element size ``size`` within ``distance`` of the bottom line (x = c_x, y = c_y - R; all z in
    3D), growing linearly to the mesh's size over ``grading`` beyond it and by ``depth_rate``
    per metre of depth below the tread (a surface layer: the patch's field is near the
    surface). Defaults of the design note: growth <= 1.3 between neighbours."""

    size: float
    distance: float
    depth_rate: float = 0.3

    def grading(self, coarse: float) -> float:
        """The length over which the size grows from ``size`` to ``coarse`` (m)."""
        return max(coarse - self.size, 0.0) / self.depth_rate

    def size_field(self, centre, outer_radius, coarse) -> str:
        """gmsh MathEval expression of the element size in the patch zone (m)."""
        cx, cy = centre
        depth = _depth(centre, outer_radius)
        rho = f"Sqrt((x-({cx}))^2+(y-({cy - outer_radius}))^2)"
        grade = max(self.grading(coarse), 1e-12)
        return (f"Max({self.size}+{self.depth_rate}*{depth},{self.size}+({coarse}-{self.size})"
                f"*Min(1,Max(0,({rho}-{self.distance})/{grade})))")


def _grade_towards_tread(model, entity_list: str, tread, size, tread_size, distance,
                         patch: Patch | None = None, centre=None, outer_radius=None) -> None:
    """Element size ``tread_size`` at the tread (curves or surfaces, ``entity_list`` "EdgesList"
    or "FacesList" of gmsh's Distance field), graded to ``size`` over ``distance``; a uniform
    ``size`` when ``tread_size`` is None or not smaller. ``patch``: finer still at the bottom
    (``Patch``), the smaller of the two sizes everywhere."""
    if patch is not None:
        tread_size = size if tread_size is None else tread_size
        depth = _depth(centre, outer_radius)
        tread = f"({tread_size}+({size}-{tread_size})*Min(1,Max(0,{depth}/{distance})))"
        field = model.mesh.field.add("MathEval")
        model.mesh.field.setString(
            field, "F", f"Min({tread},{patch.size_field(centre, outer_radius, tread_size)})")
        model.mesh.field.setAsBackgroundMesh(field)
        gmsh.option.setNumber("Mesh.CharacteristicLengthFromPoints", 0)
        gmsh.option.setNumber("Mesh.CharacteristicLengthExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMin", patch.size)
    elif tread_size is not None and tread_size < size:
        field = model.mesh.field.add("Distance")
        model.mesh.field.setNumbers(field, entity_list, tread)
        if entity_list == "EdgesList":
            model.mesh.field.setNumber(field, "NNodesByEdge", 400)
        grade = model.mesh.field.add("Threshold")
        model.mesh.field.setNumber(grade, "InField", field)
        model.mesh.field.setNumber(grade, "LcMin", tread_size)
        model.mesh.field.setNumber(grade, "LcMax", size)
        model.mesh.field.setNumber(grade, "DistMin", 0.0)
        model.mesh.field.setNumber(grade, "DistMax", distance)
        model.mesh.field.setAsBackgroundMesh(grade)
        gmsh.option.setNumber("Mesh.CharacteristicLengthFromPoints", 0)
        gmsh.option.setNumber("Mesh.CharacteristicLengthExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMin", tread_size)
    else:
        gmsh.option.setNumber("Mesh.CharacteristicLengthMin", size)
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", size)


def _distribute(comm: MPI.Comm, add, gdim: int, centre, outer_radius: float,
                hub_radius: float) -> WheelMesh:
    """Build the gmsh model on rank 0 with ``add(gmsh.model)`` and distribute it."""
    if comm.rank == 0:
        compat.gmsh_initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        add(gmsh.model)
    msh, _, facet_tags = compat.mesh_from_gmsh(gmsh.model, comm, 0, gdim=gdim)
    if comm.rank == 0:
        gmsh.finalize()
    return WheelMesh(msh, facet_tags, (float(centre[0]), float(centre[1])),
                     outer_radius, hub_radius)


def add_wheel_2d(model, centre, outer_radius, hub_radius, size, order, tread_size=None,
                 patch: Patch | None = None):
    """Add the annulus with its physical groups to a gmsh model and mesh it.

    Args:
        model: ``gmsh.model``.
        centre: (x, y) of the wheel centre (m).
        outer_radius: radius of the tread (m).
        hub_radius: radius of the hub boundary (m).
        size: target element size (m).
        order: geometric order of the elements (1 or 2; 2 keeps the wheel round).
        tread_size: element size at the tread (m), graded to ``size`` over half the tyre's
            thickness; None or >= size gives a uniform mesh.
        patch: a finer zone at the bottom (``Patch``), or None.
    """
    cx, cy = centre
    model.add("wheel")
    outer = model.occ.addDisk(cx, cy, 0.0, outer_radius, outer_radius)
    inner = model.occ.addDisk(cx, cy, 0.0, hub_radius, hub_radius)
    annulus, _ = model.occ.cut([(2, outer)], [(2, inner)])
    model.occ.synchronize()
    surface = annulus[0][1]
    hub_curves, tread_curves = [], []
    for dim, tag in model.getBoundary([(2, surface)], oriented=False):
        x0, y0, _, x1, y1, _ = model.getBoundingBox(dim, tag)
        radius = 0.25 * ((x1 - x0) + (y1 - y0))
        (hub_curves if abs(radius - hub_radius) < abs(radius - outer_radius)
         else tread_curves).append(tag)
    model.addPhysicalGroup(2, [surface], WHEEL)
    model.setPhysicalName(2, WHEEL, "wheel")
    model.addPhysicalGroup(1, hub_curves, HUB)
    model.setPhysicalName(1, HUB, "hub")
    model.addPhysicalGroup(1, tread_curves, TREAD)
    model.setPhysicalName(1, TREAD, "tread")
    gmsh.option.setNumber("General.Terminal", 0)
    _grade_towards_tread(model, "EdgesList", tread_curves, size, tread_size,
                         0.5 * (outer_radius - hub_radius), patch, centre, outer_radius)
    gmsh.option.setNumber("Mesh.Algorithm", 6)
    model.mesh.generate(2)
    model.mesh.setOrder(order)


def add_wheel_3d(model, centre, outer_radius, hub_radius, width, size, order, tread_size=None,
                 mirrored: bool = False):
    """Add the 3D tyre with its physical groups to a gmsh model and mesh it (tetrahedra).

    The tyre is the 2D annulus of ``add_wheel_2d`` in the x-y plane extruded along the axle, z,
    from -width/2 to width/2: the wheel rolls along x on a support plane y = level, and z is
    the lateral direction. Groups: volume ``WHEEL``; surfaces ``HUB`` (the inner cylinder,
    which carries the axle loads), ``TREAD`` (the outer cylinder, in contact) and ``SIDES``
    (the two flat faces, free). Args as ``add_wheel_2d``, with ``width`` (m) the tyre's width.
    ``mirrored``: mesh the half z >= 0 and reflect it (``mirror_mesh``), so that the mesh is
    symmetric about the mid-plane z = 0.
    """
    cx, cy = centre
    model.add("wheel3d")
    z0, length = (0.0, 0.5 * width) if mirrored else (-0.5 * width, width)
    outer = model.occ.addCylinder(cx, cy, z0, 0.0, 0.0, length, outer_radius)
    inner = model.occ.addCylinder(cx, cy, z0, 0.0, 0.0, length, hub_radius)
    tyre, _ = model.occ.cut([(3, outer)], [(3, inner)])
    model.occ.synchronize()
    volume = tyre[0][1]
    groups = {HUB: [], TREAD: [], SIDES: []}
    for dim, tag in model.getBoundary([(3, volume)], oriented=False):
        x0, y0, z0, x1, y1, z1 = model.getBoundingBox(dim, tag)
        if z1 - z0 < 1e-3 * width and mirrored and abs(z1) < 1e-3 * width:
            continue                        # the mid-plane: inside the mirrored tyre
        if z1 - z0 < 1e-3 * width:          # gmsh pads bounding boxes by ~1e-7
            groups[SIDES].append(tag)
        else:
            radius = 0.25 * ((x1 - x0) + (y1 - y0))
            groups[HUB if abs(radius - hub_radius) < abs(radius - outer_radius)
                   else TREAD].append(tag)
    model.addPhysicalGroup(3, [volume], WHEEL)
    model.setPhysicalName(3, WHEEL, "wheel")
    for tag, name in ((HUB, "hub"), (TREAD, "tread"), (SIDES, "sides")):
        model.addPhysicalGroup(2, groups[tag], tag)
        model.setPhysicalName(2, tag, name)
    _grade_towards_tread(model, "FacesList", groups[TREAD], size, tread_size,
                         0.5 * (outer_radius - hub_radius))
    model.mesh.generate(3)
    model.mesh.setOrder(order)
    if mirrored:
        mirror_mesh(model, width)


#: gmsh's node order of a tetrahedron (4 or 10 nodes) and a triangle (3 or 6) with two
#: vertices swapped (1 and 2, and their edges' nodes): a reflected cell keeps its orientation
_SWAPPED = {4: [0, 2, 1, 3], 11: [0, 2, 1, 3, 6, 5, 4, 7, 9, 8], 2: [0, 2, 1],
            9: [0, 2, 1, 5, 4, 3]}


def mirror_mesh(model, width: float) -> None:
    """Replace the meshed half tyre z >= 0 of ``model`` by the whole tyre: the half and its
    reflection z -> -z, sharing the mid-plane's nodes, as discrete entities with the same
    physical groups (the mid-plane's faces dropped). Node tags are 1..N, as the dolfinx gmsh
    reader expects."""
    tags, coords, _ = model.mesh.getNodes()
    order = np.argsort(tags)
    tags, xyz = np.asarray(tags)[order], np.asarray(coords).reshape(-1, 3)[order]
    number = {int(t): i + 1 for i, t in enumerate(tags)}
    off = np.abs(xyz[:, 2]) > 1e-9 * width           # not on the mid-plane: reflected
    image = np.arange(1, len(tags) + 1)
    image[off] = len(tags) + 1 + np.arange(int(off.sum()))
    reflected = xyz[off] * np.array([1.0, 1.0, -1.0])
    cells = {}
    for dim, group in [(3, WHEEL), (2, HUB), (2, TREAD), (2, SIDES)]:
        parts = []
        for entity in model.getEntitiesForPhysicalGroup(dim, group):
            types, _, nodes = model.mesh.getElements(dim, entity)
            for kind, conn in zip(types, nodes):
                local = np.array([number[int(t)] for t in conn]).reshape(
                    -1, len(_SWAPPED[kind]))
                parts.append((kind, local, image[local - 1][:, _SWAPPED[kind]]))
        cells[(dim, group)] = parts
    name = model.getPhysicalName(3, WHEEL)
    model.remove()
    model.add("wheel3d_mirrored")
    model.addDiscreteEntity(3, 1)
    model.mesh.addNodes(3, 1, list(range(1, len(tags) + len(reflected) + 1)),
                        np.vstack([xyz, reflected]).ravel().tolist())
    element = 1
    for (dim, group), parts in cells.items():
        entity = 1 if dim == 3 else model.addDiscreteEntity(2)
        for kind, half, other in parts:
            both = np.vstack([half, other])
            model.mesh.addElementsByType(entity, kind,
                                         list(range(element, element + len(both))),
                                         both.ravel().tolist())
            element += len(both)
        model.addPhysicalGroup(dim, [entity], group)
    model.setPhysicalName(3, WHEEL, name)


def build_wheel_3d(comm: MPI.Comm, centre, outer_radius: float, hub_radius: float,
                   width: float, size: float, order: int,
                   tread_size: float | None = None, mirrored: bool = False) -> WheelMesh:
    """Mesh the 3D tyre (``add_wheel_3d``) on rank 0 and distribute it over ``comm``."""
    return _distribute(comm, lambda model: add_wheel_3d(
        model, centre, outer_radius, hub_radius, width, size, order, tread_size, mirrored), 3,
        centre, outer_radius, hub_radius)


def build_wheel_2d(comm: MPI.Comm, centre, outer_radius: float, hub_radius: float,
                   size: float, order: int, tread_size: float | None = None,
                   patch: Patch | None = None) -> WheelMesh:
    """Mesh the wheel on rank 0 and distribute it over ``comm``."""
    return _distribute(comm, lambda model: add_wheel_2d(
        model, centre, outer_radius, hub_radius, size, order, tread_size, patch), 2, centre,
        outer_radius, hub_radius)
