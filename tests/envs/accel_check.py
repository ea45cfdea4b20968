"""The compiled acceleration kernel against the NumPy forward dynamics, state by state: the one
check that the multibody suite and the parity suite both make (on different models and states)."""

from __future__ import annotations

import numpy as np
from softrigid.envs import _kernels
from tolerances import SAME_FORMULA


def assert_accel_equals_forward_dynamics(model, q, qd, u) -> None:
    """``_kernels.accel`` of each row of ``q``, ``qd``, ``u`` (B, n) equals
    ``model.forward_dynamics`` to ``SAME_FORMULA``."""
    expected = model.forward_dynamics(q, qd, u)
    P = _kernels.unpack(*model.kernel_params[:2])
    n = model.n
    out, th, om, W, r = np.empty(n), np.empty(n), np.empty(n), np.empty((n, n)), np.empty(n)
    for b in range(q.shape[0]):
        _kernels.accel(q[b], qd[b], u[b], P, out, th, om, W, r)
        np.testing.assert_allclose(out, expected[b], rtol=SAME_FORMULA, atol=SAME_FORMULA)
