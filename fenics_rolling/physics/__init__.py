"""The physics of the paper as pure functions, one home for each law.

- ``kinematics``: F = I + Grad u, the Green strain and its rate (Eq. (7), F kept);
- ``materials``: the Lamé constants, St. Venant–Kirchhoff, Hooke and Kelvin–Voigt (Sec. 3);
- ``contact``: the Winkler bedding and the arctan-regularised Coulomb law (Eq. (2)-(4), (9));
- ``friction``: the friction laws behind one interface (Eq. (9), exact Coulomb, Stribeck);
- ``loads``: the axle loads on the hub, the follower moment, the ramps and the braking law;
- ``time_integration``: generalised-alpha and Newmark, parameters and updates;
- ``forms``: the virtual-work terms of the weak form (5).

The laws that post-processing also evaluates (stress, friction) take UFL expressions and numpy
arrays alike, so each is written once.
"""
