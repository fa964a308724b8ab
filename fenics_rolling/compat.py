"""Every dolfinx, UFL and numpy call whose name or signature changed between releases lives here.

The project runs on Debian 12's dolfinx 0.5.2 (UFL 2022.2, numpy 1.24) and Debian 13's dolfinx
0.9.0 (UFL 2024.2, basix.ufl elements, numpy 2). Each function below branches on a feature of
the installed release (``hasattr``), never on a version number:

- function spaces: ``fem.VectorFunctionSpace`` / ``ufl.MixedElement`` (0.5) became
  ``fem.functionspace`` with a value shape / ``basix.ufl.mixed_element`` (0.9);
- ``u.vector`` became ``u.x.petsc_vec``;
- ``dolfinx.fem.petsc`` must be imported by name (0.9);
- the bounding-box tree: ``BoundingBoxTree``/``compute_collisions`` became
  ``bb_tree``/``compute_collisions_points``;
- ``gmshio.model_to_mesh`` builds an unghosted mesh by default (0.9): the ghost mode of 0.5.2,
  ``shared_facet``, is asked for by its partitioner, so a run is partitioned alike on both;
- ``V.element.interpolation_points`` is a method up to 0.9 and a property from 0.10;
- ``np.trapz`` is ``np.trapezoid`` in numpy 2.

No module outside this one names any of these (``tests/test_compat.py`` greps the tree).
"""

from __future__ import annotations


import inspect

import numpy as np
import ufl
from dolfinx import fem, geometry
from dolfinx.io import XDMFFile
from dolfinx.mesh import GhostMode, create_cell_partitioner
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc  # noqa: F401  (0.9 no longer imports it with dolfinx.fem)

try:                                    # dolfinx <= 0.9
    from dolfinx.io import gmshio as _gmsh_io
except ImportError:                     # dolfinx >= 0.10
    from dolfinx.io import gmsh as _gmsh_io

DOLFINX_VERSION = dolfinx.__version__

#: The trapezoidal rule, ``np.trapezoid`` (numpy 2) or ``np.trapz`` (numpy 1).
trapezoid = getattr(np, "trapezoid", None) or np.trapz


def _space(msh, family: str, degree: int, shape: tuple = ()) -> fem.FunctionSpace:
    """A Lagrange-type space of the given family and degree with value ``shape``."""
    if hasattr(fem, "functionspace"):                        # dolfinx >= 0.7
        return fem.functionspace(msh, (family, degree, shape) if shape else (family, degree))
    if shape:
        return fem.VectorFunctionSpace(msh, (family, degree), dim=shape[0])
    return fem.FunctionSpace(msh, (family, degree))


def vector_space(msh, degree: int, family: str = "Lagrange",
                 dim: int | None = None) -> fem.FunctionSpace:
    """Vector space of the given family and degree with ``dim`` components (the mesh's
    geometric dimension by default)."""
    return _space(msh, family, degree, (dim or msh.geometry.dim,))


def scalar_space(msh, degree: int) -> fem.FunctionSpace:
    """Scalar Lagrange space of the given degree."""
    return _space(msh, "Lagrange", degree)


def mixed_vector_space(msh, degree: int, count: int) -> fem.FunctionSpace:
    """The product of ``count`` vector Lagrange spaces of the given degree (one mixed space)."""
    gdim = msh.geometry.dim
    if hasattr(ufl, "VectorElement"):                        # UFL <= 2023.1
        el = ufl.VectorElement("Lagrange", msh.ufl_cell(), degree)
        return fem.FunctionSpace(msh, ufl.MixedElement([el] * count))
    import basix.ufl
    el = basix.ufl.element("Lagrange", msh.basix_cell(), degree, shape=(gdim,))
    return fem.functionspace(msh, basix.ufl.mixed_element([el] * count))


def petsc_vector(u: fem.Function) -> PETSc.Vec:
    """The PETSc vector wrapping a Function's dof array (owned and ghosts)."""
    if hasattr(u.x, "petsc_vec"):                            # dolfinx >= 0.8
        return u.x.petsc_vec
    return u.vector


#: Seconds a process waits for another process's compile of the same form in the shared JIT
#: cache. dolfinx's default, 10 s, then raises TimeoutError; a form compiled in at most 1.9 s
#: on the idle 2-core machine (the suite's 321 modules), but two test workers, or runs started
#: together on an empty cache, load the machine and compile 3D P2 forms, and a lost wait
#: would fail a run for no reason of its own.
JIT_WAIT = 900


def _jit_options(compiler) -> dict:
    """The keyword of the JIT options: ``jit_params`` up to 0.6, ``jit_options`` from 0.7."""
    names = inspect.signature(compiler).parameters
    key = "jit_options" if "jit_options" in names else "jit_params"
    return {key: {"timeout": JIT_WAIT}}


def create_form(expr: ufl.Form) -> fem.FormMetaClass:
    """JIT-compile a UFL form."""
    return fem.form(expr, **_jit_options(fem.form))


def assemble_scalar(form: fem.FormMetaClass, comm: MPI.Comm) -> float:
    """Assemble a compiled scalar form and sum it over all ranks."""
    return comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def assemble_vector_into(b: PETSc.Vec, form: fem.FormMetaClass) -> None:
    """Zero ``b``, assemble a linear form into it and accumulate ghost contributions."""
    with b.localForm() as b_local:
        b_local.set(0.0)
    fem.petsc.assemble_vector(b, form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)


def assemble_vector_new(form: fem.FormMetaClass) -> PETSc.Vec:
    """Assemble a linear form into a new, ghost-accumulated PETSc vector."""
    b = fem.petsc.assemble_vector(form)     # a new vector on every release (0.10's
    b.ghostUpdate(addv=PETSc.InsertMode.ADD,  # create_vector takes spaces, not a form)
                  mode=PETSc.ScatterMode.REVERSE)
    return b


def create_matrix(form: fem.FormMetaClass) -> PETSc.Mat:
    """Create the PETSc matrix of a bilinear form's sparsity pattern."""
    return fem.petsc.create_matrix(form)


def assemble_matrix_into(A: PETSc.Mat, form: fem.FormMetaClass, bcs=(),
                         diagonal: float = 1.0) -> None:
    """Zero ``A`` and assemble a bilinear form into it; the rows and columns of Dirichlet
    conditions ``bcs`` (homogeneous here) get ``diagonal`` on the diagonal."""
    A.zeroEntries()
    fem.petsc.assemble_matrix(A, form, bcs=list(bcs), diagonal=diagonal)
    A.assemble()


def mesh_from_gmsh(model, comm: MPI.Comm, rank: int, gdim: int):
    """Distribute a gmsh model built on ``rank``: returns (mesh, cell_tags, facet_tags).

    The mesh is ghosted by shared facets on every release (0.5.2's default; 0.9's is none)."""
    kwargs = {}
    if "partitioner" in inspect.signature(_gmsh_io.model_to_mesh).parameters:
        kwargs["partitioner"] = create_cell_partitioner(GhostMode.shared_facet)
    data = _gmsh_io.model_to_mesh(model, comm, rank, gdim=gdim, **kwargs)
    if hasattr(data, "facet_tags"):                          # dolfinx >= 0.10: MeshData
        return data.mesh, data.cell_tags, data.facet_tags
    return data


def gmsh_initialize() -> None:
    """``gmsh.initialize()`` without a signal handler of its own: from gmsh 4.11 it installs
    one for SIGINT ("interruptible") and leaves the default action behind at ``finalize``,
    which would end a run at Ctrl-C without its files closed (``runner._StopFlag``)."""
    import gmsh
    if "interruptible" in inspect.signature(gmsh.initialize).parameters:
        gmsh.initialize(interruptible=False)
    else:
        gmsh.initialize()


def expression(expr, V: fem.FunctionSpace) -> fem.Expression:
    """Compile a UFL expression for interpolation into ``V``."""
    points = V.element.interpolation_points
    return fem.Expression(expr, points() if callable(points) else points,
                          **_jit_options(fem.Expression))


def locate_points(msh, points: np.ndarray) -> np.ndarray:
    """For each point (shape (n, 3)), the local cell containing it, or -1 if this rank has none."""
    tdim = msh.topology.dim
    if hasattr(geometry, "bb_tree"):                         # dolfinx >= 0.7
        tree = geometry.bb_tree(msh, tdim)
        candidates = geometry.compute_collisions_points(tree, points)
    else:
        tree = geometry.BoundingBoxTree(msh, tdim)
        candidates = geometry.compute_collisions(tree, points)
    colliding = geometry.compute_colliding_cells(msh, candidates, points)
    cells = np.full(len(points), -1, dtype=np.int32)
    for i in range(len(points)):
        links = colliding.links(i)
        if len(links) > 0:
            cells[i] = links[0]
    return cells


def open_xdmf(comm: MPI.Comm, path: str, mode: str = "w") -> XDMFFile:
    """Open an XDMF file for writing ("w") or appending ("a")."""
    return XDMFFile(comm, path, mode)


def locate_dofs(V: fem.FunctionSpace, dim: int, entities: np.ndarray) -> np.ndarray:
    """Local (block) dof numbers, ghosts included, of the closure of mesh entities of ``dim``."""
    return np.asarray(fem.locate_dofs_topological(V, dim, entities), dtype=np.int32)


def locate_dofs_sub(V_sub, V_collapsed, dim: int, entities: np.ndarray):
    """(dofs of the parent space, dofs of the collapsed sub-space) of one component on the
    closure of mesh entities; the first are unrolled indices into the parent's dof array."""
    return fem.locate_dofs_topological((V_sub, V_collapsed), dim, entities)


def global_dofs(V: fem.FunctionSpace) -> int:
    """Global number of scalar dofs of V (block size included)."""
    return V.dofmap.index_map.size_global * V.dofmap.index_map_bs


#: The nodal rules on a P1 or P2 facet (reference points, weights): the quadrature points are
#: the facet's Lagrange nodes. Interval: the trapezoidal rule, Simpson's rule; triangle: the
#: vertex rule, and for P2 the row sums of HRZ-lumped mass (vertex 1/19, edge midpoint 16/57 of
#: the area), all weights positive.
NODAL_RULES = {
    ("interval", 1): (((0.0,), (1.0,)), (0.5, 0.5)),
    ("interval", 2): (((0.0,), (1.0,), (0.5,)), (1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0)),
    ("triangle", 1): (((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)), (1.0 / 6.0,) * 3),
    ("triangle", 2): (((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (0.5, 0.5), (0.0, 0.5), (0.5, 0.0)),
                      (1.0 / 38.0,) * 3 + (8.0 / 57.0,) * 3),
}


def nodal_facet_metadata(gdim: int, degree: int) -> dict:
    """Measure metadata for a quadrature at the Lagrange nodes of the facets of a P-``degree``
    mesh of dimension ``gdim`` (FFCx's "custom" rule: points on the reference facet)."""
    points, weights = NODAL_RULES[("interval" if gdim == 2 else "triangle", degree)]
    return {"quadrature_rule": "custom", "quadrature_degree": degree,
            "quadrature_points": points, "quadrature_weights": weights}


_HDF5_SILENCED = False


def silence_hdf5_errors() -> None:
    """Stop the HDF5 libraries loaded in this process (dolfinx's, h5py's) printing their error
    stack to stderr: dolfinx still raises its RuntimeError, and a full disk is said in one line
    (``output.DiskFull``). Found in /proc/self/maps by name (libhdf5_openmpi.so.103 on Debian 12,
    .so.310 on Debian 13); a system without /proc keeps the stacks."""
    import ctypes

    global _HDF5_SILENCED
    if _HDF5_SILENCED:
        return
    _HDF5_SILENCED = True
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "/libhdf5" in line
                     and "_hl" not in line.rsplit("/", 1)[-1]}
    except OSError:
        return
    for path in sorted(paths):
        try:
            library = ctypes.CDLL(path)
            library.H5Eset_auto2.argtypes = [ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p]
            library.H5Eset_auto2(0, None, None)        # H5E_DEFAULT: the default error stack
        except (OSError, AttributeError):
            pass


#: XDMF files whose close failed (a full disk): kept, see ``close_or_keep_xdmf``
_UNCLOSED: list = []


def close_or_keep_xdmf(xdmf) -> bool:
    """Close an XDMF file (collective); False if HDF5 could not (a full disk). dolfinx's
    XDMFFile destructor closes again, and a failure there is a C++ exception out of a
    destructor, which aborts the process (seen under mpirun on 0.5.2): so a file that would
    not close is kept referenced, its destructor never run; the system closes it at exit."""
    import ctypes

    try:
        xdmf.close()
        return True
    except RuntimeError:
        _UNCLOSED.append(xdmf)
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(xdmf))    # not even at interpreter exit
        return False


def jit_cache_dir():
    """The folder of dolfinx's JIT cache (``$XDG_CACHE_HOME/fenics``): dolfinx 0.5 names its
    options ``get_parameters``, 0.9 ``get_options``."""
    import dolfinx.jit

    get = getattr(dolfinx.jit, "get_options", None) or dolfinx.jit.get_parameters
    return get()["cache_dir"]
