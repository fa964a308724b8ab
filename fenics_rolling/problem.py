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
from fenics_rolling.braking import ImplicitBrake
from fenics_rolling.physics import contact, forms, kinematics, loads, materials, time_integration
from fenics_rolling.rigid_body import RigidBody, RigidBodyIntegrals
from fenics_rolling.scalar_set import ScalarSet
from fenics_rolling.scene import Scene

#: The scalar diagnostics integrated over the bulk (``RollingProblem.scalars``).
BULK_SCALARS = ("strain_energy", "viscous_work")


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
        # the last step's state at the level where its forces acted (n+1-alpha_f), and its
        # displacement increment u_{n+1} - u_n: the force diagnostics and the energy audit's
        # work are evaluated there, consistently with the residual (``set_force_level``)
        self.u_force = fem.Function(self.V, name="displacement_at_force_level")
        self.v_force = fem.Function(self.V, name="velocity_at_force_level")
        self.du = fem.Function(self.V, name="step_increment")
        self.params = forms.SceneParameters.create(msh, scene, wheel.centre)
        #: the friction law (``physics.friction``) with the scene's Constants
        self.law = self.params.friction_law(scene.friction.law)
        #: the exact laws' history: where each node's stick spring is anchored on the support
        #: (its tangential components), set at the end of each converged step
        #: (``update_stick_anchor``); the reference position at the start
        self.stick_anchor = fem.Function(self.V, name="stick_anchor")
        self._coords = self.V.tabulate_dof_coordinates()[:, :self.gdim]
        self.stick_anchor.x.array[:] = self._coords.ravel()
        self.integrator = time_integration.Integrator.create(msh)
        self.loads = loads.AxleLoads.create(msh)        # at the residual's time level
        #: the braking moment at the unknown's rotation rate, armed by a step's solve
        self.brake = ImplicitBrake(self)
        self.measures = forms.Measures.create(msh, wheel.facet_tags,
                                              scene.solver.quadrature_degree,
                                              scene.solver.contact_quadrature_degree,
                                              scene.solver.contact_quadrature)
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
        |M|/R, B/R, |F_Z| + |A| (A its harmonic part), |F_L| and 1e-6 E R (per width)."""
        sc = self.scene
        ld, R = sc.loads, sc.wheel.outer_radius
        return max(self.weight, abs(ld.moment) / R, ld.braking_moment / R,
                   abs(ld.axle_force) + abs(ld.axle_force_amplitude),
                   abs(ld.lateral_force), 1e-6 * sc.material.young_modulus * R * sc.width)

    def _measure_hub(self) -> None:
        """The discrete hub's length and area into the Constants the axle loads use, so that
        F_G, F_Z, M and the axle mass sum exactly on any mesh (degree 1 cuts the circle short)."""
        c = self.params
        hub = loads.hub_geometry(ufl.SpatialCoordinate(self.msh), ufl.FacetNormal(self.msh),
                                 c.centre, self.measures.ds_hub)
        values = ScalarSet(self.msh, dict(enumerate(hub)), self.comm).evaluate()
        length, area = values[0], values[1]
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

    def support_factor(self, u):
        """The support length per reference tread length of the state u (``bedding.counted_per``;
        ``physics.forms.support_factor``)."""
        return forms.support_factor(u, ufl.FacetNormal(self.msh), self.scene.bedding.counted_per)

    def boundary_terms(self, u_f, v_f, phi):
        """(bedding and friction, axle loads): the terms that are nonlinear in every model kind."""
        m, c = self.measures, self.params
        X = ufl.SpatialCoordinate(self.msh)
        traction = forms.contact_traction(X, u_f, v_f, c.level, c.modulus, self.law,
                                          self.support_factor(u_f), self.stick_anchor)
        hub = loads.hub_traction(ufl.FacetNormal(self.msh), u_f, c.hub_length, c.hub_area,
                                 self.loads)
        return (forms.delta_W_contact(traction, phi, m.ds_tread),
                forms.delta_W_ext(hub, phi, m.ds_hub))

    def assemble_residual(self, b) -> None:
        """Assemble the model's residual at the current unknown ``u`` into the PETSc vector b
        (an armed brake first sets the moment from ``u``: ``braking.ImplicitBrake``)."""
        self.brake.update()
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
        """The scalar diagnostics: energies at the stored state (u_n, v_n); contact forces,
        patch measures and the works of the last step at its force level (u_force, v_force)
        with the residual's loads, over its increment du."""
        m, c = self.measures, self.params
        lmbda, mu = c.lame_lambda, c.lame_mu
        X = ufl.SpatialCoordinate(self.msh)
        u = self.u_n
        y = X[1] + u[1]
        E = kinematics.green_strain(u)
        uf, vf, du = self.u_force, self.v_force, self.du
        yf = X[1] + uf[1]
        traction = forms.contact_traction(X, uf, vf, c.level, c.modulus, self.law,
                                          self.support_factor(uf), self.stick_anchor)
        p_n, slip, trial = forms.contact_state(X, uf, vf, c.level, c.modulus, self.law,
                                               self.stick_anchor)
        hub_t = loads.hub_traction(ufl.FacetNormal(self.msh), uf, c.hub_length, c.hub_area,
                                   self.loads)
        E_rate = kinematics.green_strain_rate(uf, vf)
        S_v = materials.kelvin_voigt_stress(E_rate, lmbda, mu, c.retardation_time)
        F = kinematics.deformation_gradient(uf)
        scalars = {
            "strain_energy": materials.svk_energy_density(E, lmbda, mu) * m.dx,
            "bedding_energy": self.support_factor(u)
            * contact.bedding_energy_density(y, c.level, c.modulus) * m.ds_tread,
            "normal_force": traction[1] * m.ds_tread,
            "tangential_force": traction[0] * m.ds_tread,
            # the p_n-weighted patch mean of the slip v_x, times F_N
            "pressure_slip": traction[1] * vf[0] * m.ds_tread,
            "contact_length": contact.in_contact(yf, c.level) * m.ds_tread,
            "stick_length": self.law.sticking(p_n, slip, trial, c.stick_velocity) * m.ds_tread,
            # the works of the step's forces over its increment (J/m)
            "external_work": ufl.inner(hub_t, du) * m.ds_hub,
            "viscous_work": ufl.inner(F * S_v, ufl.grad(du)) * m.dx,
            "friction_work": forms.friction_power(traction, du) * m.ds_tread,
            "bedding_work": traction[1] * du[1] * m.ds_tread,
        }
        if self.gdim == 3:
            scalars["lateral_force"] = traction[2] * m.ds_tread
        # two compiled forms: the bulk integrals, which a linearised kind takes from its K
        # instead (``model.scalar``; not assembled over the bulk in its time loop), and the rest
        bulk = {name: scalars.pop(name) for name in BULK_SCALARS}
        self._bulk_scalars = ScalarSet(self.msh, bulk, self.comm)
        self._scalars = ScalarSet(self.msh, scalars, self.comm)
        # Contact pressure for the XDMF output (interpolated at the P-k nodes), with the
        # displacement it is drawn on (the stored state).
        self._pressure_expr = compat.expression(contact.bedding_pressure(y, c.level, c.modulus),
                                                self.Q)

    def set_force_level(self, old=None, alpha_f: float = 0.0) -> None:
        """After a step from the dof arrays ``old`` = (u_n, v_n) to the stored (u_n, v_n):
        (u_force, v_force) = the state at n+1-alpha_f, where the residual evaluated every force
        but inertia, and du = u_{n+1} - u_n. Without ``old``: the stored state itself and du = 0
        (a state that no step produced: the start, a push)."""
        uf, vf, du = self.u_force.x.array, self.v_force.x.array, self.du.x.array
        u, v = self.u_n.x.array, self.v_n.x.array
        if old is None:
            uf[:], vf[:], du[:] = u, v, 0.0
            return
        u_old, v_old = old
        uf[:] = (1.0 - alpha_f) * u + alpha_f * u_old
        vf[:] = (1.0 - alpha_f) * v + alpha_f * v_old
        du[:] = u - u_old

    def settle_work(self) -> float:
        """The settle damping's work over the last step, c v_force^T M du (J/m)."""
        c = float(self.integrator.settle_damping.value)
        return c * self.body.quadratic(self.mass_matrix, self.v_force, self.du) if c else 0.0

    def _bulk_values(self) -> dict[str, float]:
        """The strain energy and the viscous work: the model's where it has them (a
        linearised kind's, those of its K), else the nonlinear integrals."""
        own = {name: self.model.scalar(name) for name in BULK_SCALARS}
        if any(value is None for value in own.values()):
            return self._bulk_scalars.evaluate()
        return own

    def scalars(self) -> dict[str, float]:
        """Every scalar diagnostic of ``_build_scalars`` by name (one or two assemblies)."""
        return {**self._scalars.evaluate(), **self._bulk_values()}

    def scalar(self, name: str) -> float:
        """One named scalar diagnostic (``scalars``; the time loop takes them all at once)."""
        if name in BULK_SCALARS:
            return self._bulk_values()[name]
        return self._scalars.evaluate()[name]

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

    def patch_rows(self) -> np.ndarray | None:
        """The tread nodes in contact at the last step's force level (as the residual saw them),
        gathered on rank 0 (None elsewhere).

        Rows: node, theta, x - z1 (the centre at that level), y, slip v_x, p_n, p_t (Eq. (9) at
        the node), stick,
        and in 3D z, slip v_z, p_tz; see ``output.patch_columns``. Nodal values, each node once
        (ghost copies dropped).
        """
        c, gdim = self.params, self.gdim
        law = c.friction_law(self.law.name, numbers=True)
        centre_x = self.mass_centre[0] + self.body.dot("x", self.u_force) / self.body.mass
        local, glob, theta, X = self.tread_nodes()
        u = self.u_force.x.array.reshape(-1, gdim)[local]
        v = self.v_force.x.array.reshape(-1, gdim)[local]
        y = X[:, 1] + u[:, 1]
        level, k = float(c.level.value), float(c.modulus.value)
        hit = y < level
        p_n = k * (level - y[hit])
        slip = self._in_plane(v[hit])
        if law.exact:
            # the step's traction, from the anchor it left: p_t = k_t (a - x) (``anchor``)
            x = self._in_plane(X[hit] + u[hit])
            anchor = self._in_plane(self.stick_anchor.x.array.reshape(-1, gdim)[local][hit])
            p_t = law.k_t * (anchor - x)
        else:
            p_t = law.traction(p_n, slip)
        stick = law.sticking(p_n, slip, p_t, float(c.stick_velocity.value))
        if gdim == 2:
            p_t, slip = p_t[:, None], slip[:, None]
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

    def _in_plane(self, values: np.ndarray) -> np.ndarray:
        """The support-plane components of nodal vectors (n, gdim): x in 2D (n,), (x, z) in 3D
        (n, 2), a copy."""
        return values[:, 0].copy() if self.gdim == 2 else values[:, [0, 2]]

    def update_stick_anchor(self) -> None:
        """After a converged step, the exact laws' anchors at its force level:
        a = x + p_t / k_t (``physics.friction``), node by node at every local node (owned and
        ghosts alike, so that every rank holds the value that its tread integrals read)."""
        if not self.law.exact:
            return
        c, gdim = self.params, self.gdim
        law = c.friction_law(self.law.name, numbers=True)
        X, u = self._coords, self.u_force.x.array.reshape(-1, gdim)
        x = self._in_plane(X + u)
        slip = self._in_plane(self.v_force.x.array.reshape(-1, gdim))
        anchor = self.stick_anchor.x.array.reshape(-1, gdim)
        p_n = float(c.modulus.value) * np.maximum(float(c.level.value) - X[:, 1] - u[:, 1], 0.0)
        p_t = law.traction(p_n, slip, law.trial_traction(x, self._in_plane(anchor)))
        anchor[:, 0 if gdim == 2 else [0, 2]] = law.anchor(x, p_t)

    @property
    def num_dofs(self) -> int:
        return compat.global_dofs(self.V)
