"""Test tolerances, kept in one place (and why each is what it is)."""

# Two implementations of the same floating-point formula (NumPy vs compiled): rounding only.
SAME_FORMULA = 1e-10
# Same code path, batched vs single, serial vs threaded: rounding only, per the issue.
BATCHED = 1e-12
# Central finite differences with step 1e-6 on O(1) quantities: truncation ~1e-12, rounding
# ~1e-10 (eps / h).
FINITE_DIFFERENCE = 1e-6
# Adaptive quadrature of the paper's integrals.
QUADRATURE = 1e-10
# Energy drift of RK4 at 1 ms over 10 s of the undamped finger (the design target: 1e-6 relative, docs/models.md).
ENERGY_DRIFT = 1e-6
# Deviation from a DOP853 reference at rtol 1e-10 over 10 s of the finger (issue target).
ACCURACY = 1e-7
# Newton's tolerance on the equilibrium residual (N m).
EQUILIBRIUM = 1e-9
