"""Post-processing of run folders: figures, wheel pictures, the report, run comparison.

- ``plotting``: ``fenics-rolling plot DIR``, ``plot_folder``: figures, pictures and report;
- ``figures``: the paper's Figs. 2-4, the patch map, the energy audit (matplotlib);
- ``fields``: the field parts (``fields.xdmf``) read with h5py, the von Mises stress of the
  P2 cells;
- ``pictures``: the deformed wheel drawn off-screen with pyvista, the drive animation;
- ``stress_3d``, ``footprint``, ``pictures_3d``: a 3D run's von Mises stress (tetrahedra), its
  contact footprint (p_n, its integral, the patch's traction and stick), and their pictures;
- ``report``: ``report.md`` and ``report.html`` with the key numbers;
- ``compare``: ``fenics-rolling compare DIR ... --out FOLDER``.

Every module reads run folders through ``fenics_rolling.run_folder`` and evaluates the
model's laws through ``fenics_rolling.physics``; none imports dolfinx, PETSc or MPI.
"""
