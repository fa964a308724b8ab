"""The solvers of a step: PETSc Newton (``snes``), the condensed Newton on a stored factor
(``condensed``, with ``bulk_factor`` and ``anderson``), exact Newton behind it (``fallback``),
the mass solve (``mass``), and every "auto" rule with the solver's construction (``select``)."""
