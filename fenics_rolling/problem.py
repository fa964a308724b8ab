"""The discrete rolling-wheel problem: spaces, unknowns, the shared terms and the diagnostics.

``RollingProblem`` owns what every model kind shares on one mesh: the function spaces, the
state (u, u_n, v_n, a_n), the scene's parameters, the integrator's and the loads' levels (all
fem.Constants, so a scene compiles once), the measures, the boundary terms that are nonlinear in
every kind (bedding, friction, axle loads), and the diagnostics at the stored state: the scalar
forms (contact forces, energies, powers), the rigid-body motion of Eq. (6)
(``rigid_body.RigidBodyIntegrals``) and the patch rows. The bulk forces are the model's
(``models/``: ``problem.model``), which assembles the residual; the problem holds no solver.
"""

from __future__ import annotations

import typing

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fenics_rolling import compat, geometry, profiling
from fenics_rolling.physics import contact, forms, kinematics, loads, materials, time_integration
from fenics_rolling.rigid_body import RigidBody, RigidBodyIntegrals
from fenics_rolling.scene import Scene


class RollingProblem:
    """One scene's wheel on its mesh: state, shared forms and diagnostics (see module doc)."""

    def __init__(self, scene: Scene, wheel: geometry.WheelMesh, comm: MPI.Comm = MPI.COMM_WORLD):
        self.scene = scene
        self.comm = comm
        self.wheel = wheel
        msh = self.msh = wheel.msh
        self.gdim = msh.geometry.dim
        self.V = compat.vector_space(msh, scene.mesh.degree)
        self.Q = compat.scalar_space(msh, scene.mesh.degree)
        self.u = fem.Function(self.V, name="displacement")
        self.u_n = fem.Function(self.V, name="displacement")
        self.v_n = fem.Function(self.V, name="velocity")
        self.a_n = fem.Function(self.V, name="acceleration")
        self.pressure = fem.Function(self.Q, name="contact_pressure")
        self.params = forms.SceneParameters.create(msh, scene, wheel.centre)
        self.integrator = time_integration.Integrator.create(msh)
        self.loads = loads.AxleLoads.create(msh)        # at the residual's time level
        self.loads_now = loads.AxleLoads.create(msh)    # at the time of the stored state
        self.measures = forms.Measures.create(msh, wheel.facet_tags,
                                              scene.solver.quadrature_degree,
                                              scene.solver.contact_quadrature_degree)
        #: the bulk model (models/), set by ``models.create_problem``
        self.model = None
        self.matrix_assemblies = 0
        self._tread = None
        self._constrain_sides()
        self._measure_hub()
        with profiling.timer("jit"):    # JIT (or cache load) + one-off assembly
            self._build_scalars()
            self.body = RigidBodyIntegrals(self.V, self.measures, self.params,
                                           self.params.line_mass, comm, self.matrix)

    # -- parameters ---------------------------------------------------------------------------
    @property
    def wheel_mass(self) -> float:
        """Mass of the wheel body per unit width (kg/m), from the discrete geometry."""
        return self.body.mass

    @property
    def mass_centre(self) -> tuple:
        """The reference configuration's centre of mass X_c."""
        return self.body.mass_centre

    @property
    def area(self) -> float:
        """Area of the discrete wheel (m^2)."""
        return self.body.mass / float(self.params.density.value)

    @property
    def weight(self) -> float:
        """Total weight on the bedding, (wheel + axle mass) g + F_G (N/m; N in 3D)."""
        ld = self.scene.loads
        return (self.wheel_mass + ld.axle_mass) * ld.gravity + ld.axle_load

    @property
    def force_scale(self) -> float:
        """The scale of the residual's tolerance (N/m; N in 3D): the largest of the weight,
        |M|/R, B/R, |F_Z|, |F_L| and 1e-6 E R (per width)."""
        sc = self.scene
        ld, R = sc.loads, sc.wheel.outer_radius
        return max(self.weight, abs(ld.moment) / R, ld.braking_moment / R, abs(ld.axle_force),
                   abs(ld.lateral_force), 1e-6 * sc.material.young_modulus * R * sc.width)

    def _measure_hub(self) -> None:
        """The discrete hub's length and area into the Constants the axle loads use, so that
        F_G, F_Z, M and the axle mass sum exactly on any mesh (degree 1 cuts the circle short)."""
        c = self.params
        length, area = (compat.assemble_scalar(compat.create_form(f), self.comm) for f in
                        loads.hub_geometry(ufl.SpatialCoordinate(self.msh),
                                           ufl.FacetNormal(self.msh), c.centre,
                                           self.measures.ds_hub))
        c.hub_length.value = length
        c.hub_area.value = area
        c.line_mass.value = self.scene.loads.axle_mass / length

    def _constrain_sides(self) -> None:
        """``model.sides = "plane-strain"``: u_z = 0 on both sides (3D). ``bcs`` holds the
        dolfinx condition for Jacobian assembly, ``constrained`` the owned entries of the dof
        array (block index * 3 + 2) whose residual is set to zero."""
        self.bcs, self.constrained = [], np.zeros(0, dtype=np.int32)
        if self.gdim != 3 or self.scene.model.sides != "plane-strain":
            return
        facets = self.wheel.facet_tags.find(geometry.SIDES)
        Vz, _ = self.V.sub(2).collapse()
        dofs = compat.locate_dofs_sub(self.V.sub(2), Vz, self.msh.topology.dim - 1, facets)
        zero = fem.Function(Vz)
        self.bcs = [fem.dirichletbc(zero, dofs, self.V.sub(2))]
        owned = self.V.dofmap.index_map.size_local * 3
        self.constrained = dofs[0][dofs[0] < owned]

    def constrain(self, b) -> None:
        """Zero the residual (a PETSc vector, owned part) at the constrained dofs."""
        if len(self.constrained):
            b.array[self.constrained] = 0.0

    # -- the shared terms of the residual ------------------------------------------------------
    def time_levels(self):
        """(a_{n+1-alpha_m}, u_{n+1-alpha_f}, v_{n+1-alpha_f}) as UFL expressions of the unknown."""
        return time_integration.levels(self.u, self.u_n, self.v_n, self.a_n, self.integrator)

    def boundary_terms(self, u_f, v_f, phi):
        """(bedding and friction, axle loads): the terms that are nonlinear in every model kind."""
        m, c = self.measures, self.params
        X = ufl.SpatialCoordinate(self.msh)
        traction = forms.contact_traction(X, u_f, v_f, c.level, c.modulus, c.friction_coefficient,
                                          c.regularisation_velocity, self.scene.friction.law)
        hub = loads.hub_traction(ufl.FacetNormal(self.msh), u_f, c.hub_length, c.hub_area,
                                 self.loads)
        return (forms.delta_W_contact(traction, phi, m.ds_tread),
                forms.delta_W_ext(hub, phi, m.ds_hub))

    def assemble_residual(self, b) -> None:
        """Assemble the model's residual at the current unknown ``u`` into the PETSc vector b."""
        self.model.assemble_residual(b)
        self.constrain(b)

    def matrix(self, a) -> typing.Any:
        """Assemble a bilinear form into a new matrix (done once per scene; counted)."""
        self.matrix_assemblies += 1
        form = compat.create_form(a)
        A = compat.create_matrix(form)
        compat.assemble_matrix_into(A, form)
        return A

    # -- diagnostics at the stored state (u_n, v_n) ---------------------------------------------
    def _build_scalars(self) -> None:
        m, c = self.measures, self.params
        lmbda, mu = c.lame_lambda, c.lame_mu
        X = ufl.SpatialCoordinate(self.msh)
        u, v = self.u_n, self.v_n
        y = X[1] + u[1]
        traction = forms.contact_traction(X, u, v, c.level, c.modulus, c.friction_coefficient,
                                          c.regularisation_velocity, self.scene.friction.law)
        E = kinematics.green_strain(u)
        E_rate = kinematics.green_strain_rate(u, v)
        S_v = materials.kelvin_voigt_stress(E_rate, lmbda, mu, c.retardation_time)
        hub_t = loads.hub_traction(ufl.FacetNormal(self.msh), u, c.hub_length, c.hub_area,
                                   self.loads_now)
        slip = forms.slip_velocity(v)
        scalars = {
            "strain_energy": materials.svk_energy_density(E, lmbda, mu) * m.dx,
            "bedding_energy": contact.bedding_energy_density(y, c.level, c.modulus) * m.ds_tread,
            "external_power": ufl.inner(hub_t, v) * m.ds_hub,
            "viscous_power": ufl.inner(S_v, E_rate) * m.dx,
            "friction_power": forms.friction_power(traction, v) * m.ds_tread,
            "normal_force": traction[1] * m.ds_tread,
            "tangential_force": traction[0] * m.ds_tread,
            "contact_length": contact.in_contact(y, c.level) * m.ds_tread,
            "stick_length": contact.sticking(y, c.level, slip, c.stick_velocity) * m.ds_tread,
        }
        if self.gdim == 3:
            scalars["lateral_force"] = traction[2] * m.ds_tread
        self._scalar_forms = {k: compat.create_form(f) for k, f in scalars.items()}
        # Contact pressure for the XDMF output (interpolated at the P-k nodes).
        self._pressure_expr = compat.expression(contact.bedding_pressure(y, c.level, c.modulus),
                                                self.Q)

    def scalar(self, name: str) -> float:
        """One named scalar diagnostic at the stored state (u_n, v_n). The strain energy and the
        viscous power are the model's (a linearised kind's are those of its K)."""
        own = getattr(self.model, "scalar", None)
        value = own(name) if own is not None else None
        if value is not None:
            return value
        return compat.assemble_scalar(self._scalar_forms[name], self.comm)

    def kinetic_energy(self) -> float:
        """1/2 int rho |v|^2 dX, axle mass included (J/m)."""
        return self.body.kinetic_energy(self.v_n)

    def gravity_potential(self) -> float:
        """int rho g u_y dX (+ axle mass) at the scene's full gravity (J/m)."""
        return self.scene.loads.gravity * self.body.dot("gravity", self.u_n)

    def rigid_body(self) -> RigidBody:
        """Rigid-body motion of Eq. (6) at the stored state (``rigid_body`` module)."""
        return self.body.motion(self.u_n, self.v_n)

    @property
    def mass_matrix(self):
        """Consistent mass matrix of the body and the axle mass (PETSc Mat)."""
        return self.body.M_total

    def update_pressure(self) -> None:
        """Interpolate the bedding pressure into the output field."""
        self.pressure.interpolate(self._pressure_expr)

    def tread_nodes(self):
        """Local node numbers (ghosts included), global numbers, reference angles (from the
        lowest tread point, counter-clockwise) and reference coordinates of the tread nodes."""
        if self._tread is None:
            facets = self.wheel.facet_tags.find(geometry.TREAD)
            local = compat.locate_dofs(self.V, self.msh.topology.dim - 1, facets)
            glob = self.V.dofmap.index_map.local_to_global(local)
            X = self.V.tabulate_dof_coordinates()[local, :self.gdim]
            r = X[:, :2] - np.asarray(self.wheel.centre[:2])
            self._tread = (local, glob, np.arctan2(r[:, 0], -r[:, 1]), X)
        return self._tread

    def patch_rows(self, centre_x: float) -> np.ndarray | None:
        """The tread nodes in contact at the stored state, gathered on rank 0 (None elsewhere).

        Rows: node, theta, x - centre_x, y, slip v_x, p_n, p_t (Eq. (9) at the node), stick,
        and in 3D z, slip v_z, p_tz; see ``output.patch_columns``. Nodal values, each node once
        (ghost copies dropped).
        """
        c, law, gdim = self.params, self.scene.friction.law, self.gdim
        local, glob, theta, X = self.tread_nodes()
        u = self.u_n.x.array.reshape(-1, gdim)[local]
        v = self.v_n.x.array.reshape(-1, gdim)[local]
        y = X[:, 1] + u[:, 1]
        level, k = float(c.level.value), float(c.modulus.value)
        hit = y < level
        p_n = k * (level - y[hit])
        slip = v[hit][:, [0, 2]] if gdim == 3 else v[hit, :1]
        kappa, nu = float(c.friction_coefficient.value), float(c.regularisation_velocity.value)
        if law == "none":
            p_t = np.zeros_like(slip)
        elif gdim == 2:
            p_t = contact.arctan_friction(p_n, slip[:, 0], kappa, nu)[:, None]
        else:
            p_t = contact.arctan_friction_vector(p_n, slip, kappa, nu)
        stick = np.sqrt(np.sum(slip**2, axis=1)) < float(c.stick_velocity.value)
        columns = [glob[hit], theta[hit], X[hit, 0] + u[hit, 0] - centre_x, y[hit], slip[:, 0],
                   p_n, p_t[:, 0], stick]
        if gdim == 3:
            columns += [X[hit, 2] + u[hit, 2], slip[:, 1], p_t[:, 1]]
        rows = np.column_stack(columns)
        gathered = self.comm.gather(rows, root=0)
        if self.comm.rank != 0:
            return None
        rows = np.vstack(gathered)
        _, first = np.unique(rows[:, 0], return_index=True)
        rows = rows[first]
        return rows[np.argsort(rows[:, 2])]

    @property
    def num_dofs(self) -> int:
        return compat.global_dofs(self.V)
