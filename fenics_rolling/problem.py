"""The discrete rolling-wheel problem: spaces, unknowns, compiled forms and diagnostics.

``RollingProblem`` owns everything of one scene that is JIT-compiled: the residual of Eq. (5)
with its Jacobian, and the scalar diagnostics (rigid-body motion of Eq. (6), contact forces,
energies). Everything that varies during a run is a ``fem.Constant`` here, so a scene compiles
once. Linear functionals of the state (centre of mass, mean velocity, best-fit rotation) are
precomputed vectors, quadratic ones (kinetic energy, angular momentum) precomputed matrices: a
diagnostic costs a dot product, not an assembly.
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fenics_rolling import compat, contact, forms, geometry, kinematics, materials, profiling
from fenics_rolling import scene as scene_module
from fenics_rolling.scene import Scene
from fenics_rolling.solver import NewtonSolver


@dataclasses.dataclass
class RigidBody:
    """Rigid-body motion eta(X) = D(alpha) X + z of Eq. (6), from averages over the body.

    ``centre`` and ``velocity`` have gdim components; ``angle_wrapped`` and ``omega_z`` are the
    rotation about the axle (z). In 3D ``omega_x``, ``omega_y`` are the rates about the other
    axes, and ``camber`` (axle tilted up at +z) and ``yaw`` (axle turned towards +x at +z) the
    tilt of the best-fit rotation's axle.
    """

    centre: tuple
    velocity: tuple
    angle_wrapped: float
    omega_z: float
    angular_momentum: float = 0.0
    polar_inertia: float = 0.0
    omega_x: float = 0.0
    omega_y: float = 0.0
    camber: float = 0.0
    yaw: float = 0.0


class RollingProblem:
    """Nonlinear (finite-deformation) model of the scene's wheel: forms and diagnostics."""

    def __init__(self, scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD):
        self.scene = scene
        self.comm = comm
        w, me = scene.wheel, scene.mesh
        with profiling.timer("mesh"):
            if me.dim == 3:
                self.wheel = geometry.build_wheel_3d(comm, scene.reference_centre,
                                                     w.outer_radius, w.hub_radius, w.width,
                                                     me.size, me.degree, me.tread_size)
            else:
                self.wheel = geometry.build_wheel_2d(comm, scene.reference_centre,
                                                     w.outer_radius, w.hub_radius, me.size,
                                                     me.degree, me.tread_size)
        msh = self.wheel.msh
        self.msh = msh
        self.gdim = msh.geometry.dim
        self.V = compat.vector_space(msh, scene.mesh.degree)
        self.Q = compat.scalar_space(msh, scene.mesh.degree)
        V = self.V
        self.u = fem.Function(V, name="displacement")
        self.u_n = fem.Function(V, name="displacement")
        self.v_n = fem.Function(V, name="velocity")
        self.a_n = fem.Function(V, name="acceleration")
        self.pressure = fem.Function(self.Q, name="contact_pressure")
        self.params = forms.SceneParameters.create(msh, scene, self.wheel.centre)
        self.integrator = forms.Integrator.create(msh)
        self.loads = forms.AxleLoads.create(msh)        # at the residual's time level
        self.loads_now = forms.AxleLoads.create(msh)    # at the time of the stored state
        self.measures = forms.Measures.create(msh, self.wheel.facet_tags,
                                              scene.solver.quadrature_degree,
                                              scene.solver.contact_quadrature_degree)
        self.matrix_assemblies = 0
        self._tread = None
        self._constrain_sides()
        self._measure_hub()
        with profiling.timer("jit"):    # JIT (or cache load) + one-off assembly
            self._build_residual()
            self._build_diagnostics()

    # -- parameters ---------------------------------------------------------------------------
    @property
    def wheel_mass(self) -> float:
        """Mass of the wheel body per unit width (kg/m), from the discrete geometry."""
        return self._mass

    @property
    def area(self) -> float:
        """Area of the discrete wheel (m^2)."""
        return self._mass / float(self.params.density.value)

    def _measure_hub(self) -> None:
        """The discrete hub's length and area into the Constants the axle loads use, so that
        F_G, F_Z, M and the axle mass sum exactly on any mesh (degree 1 cuts the circle short)."""
        c = self.params
        length, area = (compat.assemble_scalar(compat.create_form(f), self.comm) for f in
                        forms.hub_geometry(ufl.SpatialCoordinate(self.msh),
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

    # -- residual and Jacobian ----------------------------------------------------------------
    def _time_levels(self):
        """(a_{n+1-alpha_m}, u_{n+1-alpha_f}, v_{n+1-alpha_f}) as UFL expressions of the unknown."""
        it = self.integrator
        u, u_n, v_n, a_n = self.u, self.u_n, self.v_n, self.a_n
        a = forms.newmark_acceleration(u, u_n, v_n, a_n, it.dt, it.beta)
        v = forms.newmark_velocity(v_n, a_n, a, it.dt, it.gamma)
        a_m = (1.0 - it.alpha_m) * a + it.alpha_m * a_n
        u_f = (1.0 - it.alpha_f) * u + it.alpha_f * u_n
        v_f = (1.0 - it.alpha_f) * v + it.alpha_f * v_n
        return a_m, u_f, v_f

    def _boundary_terms(self, u_f, v_f, phi):
        """(bedding and friction, axle loads): the terms that are nonlinear in every model kind."""
        m, c = self.measures, self.params
        X = ufl.SpatialCoordinate(self.msh)
        traction = forms.contact_traction(X, u_f, v_f, c.level, c.modulus, c.friction_coefficient,
                                          c.regularisation_velocity, self.scene.friction.law)
        hub = forms.hub_traction(ufl.FacetNormal(self.msh), u_f, c.hub_length, c.hub_area,
                                 self.loads)
        return (forms.delta_W_contact(traction, phi, m.ds_tread),
                forms.delta_W_ext(hub, phi, m.ds_hub))

    def _residual(self):
        """The residual of Eq. (5), a UFL form in the unknown u (full F, generalised-alpha)."""
        m, it, c = self.measures, self.integrator, self.params
        lmbda, mu, rho = c.lame_lambda, c.lame_mu, c.density
        phi = ufl.TestFunction(self.V)
        a_m, u_f, v_f = self._time_levels()
        lm, ds_lm = c.line_mass, m.ds_hub
        R = (it.inertia * forms.delta_W_kin(rho, a_m, phi, m.dx, lm, ds_lm)
             + forms.delta_W_int(u_f, phi, lmbda, mu, m.dx)
             + forms.delta_W_visc(u_f, v_f, phi, lmbda, mu, c.retardation_time, m.dx)
             + forms.delta_W_settle(rho, v_f, phi, it.settle_damping, m.dx, lm, ds_lm)
             + forms.delta_W_grav(rho, self.loads.gravity, phi, m.dx, lm, ds_lm)
             + sum(self._boundary_terms(u_f, v_f, phi)))
        return R

    def _build_residual(self) -> None:
        R = self._residual()
        self.residual_form = compat.create_form(R)
        self.jacobian_form = compat.create_form(
            ufl.derivative(R, self.u, ufl.TrialFunction(self.V)))

    def assemble_residual(self, b) -> None:
        """Assemble the residual at the current unknown ``u`` into the PETSc vector ``b``."""
        compat.assemble_vector_into(b, self.residual_form)
        self.constrain(b)

    def newton_solver(self, snes_type: str, atol: float) -> NewtonSolver:
        """PETSc SNES Newton on this model's residual with its exact Jacobian."""
        sc = self.scene.solver
        return NewtonSolver(self.comm, self.residual_form, self.jacobian_form, self.u,
                            snes_type=snes_type, max_iterations=sc.max_iterations, atol=atol,
                            linear_solver=scene_module.linear_solver(self.scene, self.num_dofs),
                            bcs=self.bcs,
                            constrain=self.constrain)

    def make_solver(self, atol: float):
        """The nonlinear solver of this model: PETSc SNES (Newton) with the exact Jacobian."""
        return self.newton_solver(scene_module.nonlinear_solver(self.scene, self.num_dofs),
                                  atol)

    # -- diagnostics --------------------------------------------------------------------------
    def _build_diagnostics(self) -> None:
        m, c = self.measures, self.params
        lmbda, mu, rho = c.lame_lambda, c.lame_mu, c.density
        X = ufl.SpatialCoordinate(self.msh)
        u, v = self.u_n, self.v_n
        y = X[1] + u[1]
        traction = forms.contact_traction(X, u, v, c.level, c.modulus, c.friction_coefficient,
                                          c.regularisation_velocity, self.scene.friction.law)
        E = kinematics.green_strain(u)
        E_rate = kinematics.green_strain_rate(u, v)
        S_v = materials.kelvin_voigt_stress(E_rate, lmbda, mu, c.retardation_time)
        hub_t = forms.hub_traction(ufl.FacetNormal(self.msh), u, c.hub_length, c.hub_area,
                                   self.loads_now)
        stick = c.stick_velocity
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
            "stick_length": contact.sticking(y, c.level, slip, stick) * m.ds_tread,
        }
        if self.gdim == 3:
            scalars["lateral_force"] = traction[2] * m.ds_tread
        self._scalar_forms = {k: compat.create_form(f) for k, f in scalars.items()}

        # Linear functionals and quadratic forms of the state, assembled once.
        phi = ufl.TestFunction(self.V)
        trial = ufl.TrialFunction(self.V)
        one = fem.Constant(self.msh, np.float64(1.0))
        self._mass = compat.assemble_scalar(compat.create_form(rho * one * m.dx), self.comm)
        gdim = self.gdim
        first = [compat.assemble_scalar(compat.create_form(rho * X[i] * m.dx), self.comm)
                 for i in range(gdim)]
        self.mass_centre = tuple(f / self._mass for f in first)
        c.mass_centre.value[:] = self.mass_centre
        Xc = X - c.mass_centre
        Xc_xy, phi_xy = ufl.as_vector((Xc[0], Xc[1])), ufl.as_vector((phi[0], phi[1]))
        # the rotation about the axle is fitted in the plane of the wheel (x, y), so in 3D
        # it is the 2D fit of every section, mass-weighted
        self._inertia0 = compat.assemble_scalar(
            compat.create_form(rho * ufl.inner(Xc_xy, Xc_xy) * m.dx), self.comm)
        lm, ds_lm = c.line_mass, m.ds_hub
        axes = "xyz"[:gdim]
        linear = {axis: rho * phi[i] * m.dx for i, axis in enumerate(axes)}
        linear.update({
            "cos": rho * ufl.inner(Xc_xy, phi_xy) * m.dx,
            "sin": rho * kinematics.cross_2d(Xc, phi) * m.dx,
            "gravity": rho * phi[1] * m.dx + lm * phi[1] * ds_lm,
        })
        if gdim == 3:
            # H_ij = int rho x_i (X - X_c)_j: linear in u (H0 + h_ij . u); its polar factor is
            # the best-fit 3D rotation (camber, yaw). L_x, L_y: angular momentum about x, y.
            for i in range(3):
                for j in range(3):
                    linear[f"H{i}{j}"] = rho * phi[i] * Xc[j] * m.dx
            linear["Lx"] = rho * (Xc[1] * phi[2] - Xc[2] * phi[1]) * m.dx
            linear["Ly"] = rho * (Xc[2] * phi[0] - Xc[0] * phi[2]) * m.dx
            self._H0 = np.array([[compat.assemble_scalar(
                compat.create_form(rho * Xc[i] * Xc[j] * m.dx), self.comm) for j in range(3)]
                for i in range(3)])
            # reference inertia about the x and y axes through the mass centre
            self._inertia_xy = (self._H0[1, 1] + self._H0[2, 2], self._H0[0, 0] + self._H0[2, 2])
        self._vectors = {k: compat.assemble_vector_new(compat.create_form(f))
                         for k, f in linear.items()}
        mass = rho * ufl.inner(trial, phi) * m.dx
        self._M_body = self._matrix(mass)
        self._M_total = self._matrix(mass + lm * ufl.inner(trial, phi) * ds_lm)
        self._C_cross = self._matrix(rho * kinematics.cross_2d(trial, phi) * m.dx)
        # the in-plane mass, for the polar inertia about the axle: the body's in 2D
        self._M_plane = self._M_body
        if gdim == 3:
            self._M_plane = self._matrix(rho * ufl.inner(ufl.as_vector((trial[0], trial[1])),
                                                         phi_xy) * m.dx)
            self._C_cross_x = self._matrix(rho * (trial[1] * phi[2] - trial[2] * phi[1]) * m.dx)
            self._C_cross_y = self._matrix(rho * (trial[2] * phi[0] - trial[0] * phi[2]) * m.dx)
        self._work = self._M_body.createVecRight()

        # Contact pressure for the XDMF output (interpolated at the P-k nodes).
        self._pressure_expr = compat.expression(contact.bedding_pressure(y, c.level, c.modulus),
                                                self.Q)

    def _matrix(self, a) -> typing.Any:
        """Assemble a bilinear form into a new matrix (done once per scene; counted)."""
        self.matrix_assemblies += 1
        form = compat.create_form(a)
        A = compat.create_matrix(form)
        compat.assemble_matrix_into(A, form)
        return A

    def _quadratic(self, A, x, y) -> float:
        A.mult(compat.petsc_vector(x), self._work)
        return self._work.dot(compat.petsc_vector(y))

    def _dot(self, name: str, f: fem.Function) -> float:
        return self._vectors[name].dot(compat.petsc_vector(f))

    def scalar(self, name: str) -> float:
        """Assemble one named scalar diagnostic at the stored state (u_n, v_n)."""
        return compat.assemble_scalar(self._scalar_forms[name], self.comm)

    def kinetic_energy(self) -> float:
        """1/2 int rho |v|^2 dX, axle mass included (J/m)."""
        return 0.5 * self._quadratic(self._M_total, self.v_n, self.v_n)

    def gravity_potential(self) -> float:
        """int rho g u_y dX (+ axle mass) at the scene's full gravity (J/m)."""
        return self.scene.loads.gravity * self._dot("gravity", self.u_n)

    def rigid_body(self) -> RigidBody:
        """Rigid-body motion of Eq. (6) at the stored state.

        z = mass-weighted mean of x; the rotation is the least-squares fit of x - z to
        D(alpha)(X - X_c) (in 2D, alpha = atan2(sum of cross, sum of dot products)), which is the
        minimiser of Eq. (6) read as a squared norm; omega_z = L / I_c is the rate of a rigid
        rotation with the body's angular momentum L and polar inertia I_c about z.
        """
        u, v, mass = self.u_n, self.v_n, self._mass
        axes = "xyz"[:self.gdim]
        ubar = tuple(self._dot(a, u) / mass for a in axes)
        vbar = tuple(self._dot(a, v) / mass for a in axes)
        centre = tuple(x0 + du for x0, du in zip(self.mass_centre, ubar))
        c = self._inertia0 + self._dot("cos", u)
        s = self._dot("sin", u)
        ang_mom = (self._dot("sin", v) + self._quadratic(self._C_cross, u, v)
                   - mass * (ubar[0] * vbar[1] - ubar[1] * vbar[0]))
        # int rho |(x - z)_xy|^2, the polar inertia about the axle through the centre
        polar = (self._inertia0 + 2.0 * self._dot("cos", u)
                 + self._quadratic(self._M_plane, u, u) - mass * (ubar[0]**2 + ubar[1]**2))
        body = RigidBody(centre, vbar, math.atan2(s, c), ang_mom / polar, ang_mom, polar)
        if self.gdim == 3:
            body.omega_x, body.omega_y = (
                (self._dot(f"L{a}", v) + self._quadratic(C, u, v)
                 - mass * (ubar[i] * vbar[j] - ubar[j] * vbar[i])) / inertia
                for a, C, (i, j), inertia in zip("xy", (self._C_cross_x, self._C_cross_y),
                                                  ((1, 2), (2, 0)), self._inertia_xy))
            H = self._H0 + np.array([[self._dot(f"H{i}{j}", u) for j in range(3)]
                                     for i in range(3)])
            left, _, right = np.linalg.svd(H)
            rotation = left @ right
            if np.linalg.det(rotation) < 0.0:
                left[:, -1] *= -1.0
                rotation = left @ right
            axle = rotation[:, 2]
            body.camber = math.asin(max(-1.0, min(1.0, axle[1])))
            body.yaw = math.atan2(axle[0], axle[2])
        return body

    @property
    def mass_matrix(self):
        """Consistent mass matrix of the body and the axle mass (PETSc Mat)."""
        return self._M_total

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
        nu = float(c.regularisation_velocity.value)
        speed = np.sqrt(np.sum(slip**2, axis=1) + (contact.SLIP_FLOOR * nu) ** 2)
        if law == "none":
            p_t = np.zeros_like(slip)
        elif gdim == 2:
            p_t = -(2.0 * float(c.friction_coefficient.value) / math.pi) * (
                p_n * np.arctan(slip[:, 0] / nu))[:, None]
        else:
            p_t = -(2.0 * float(c.friction_coefficient.value) / math.pi) * (
                p_n * np.arctan(speed / nu) / speed)[:, None] * slip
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

