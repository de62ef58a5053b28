"""Compiled DAE form: residual and sparse Jacobian against the reference implementation and FD."""

from __future__ import annotations

import numpy as np
import pytest

from gridforming.dae import DaeForm
from gridforming.events import ConverterTrip, EventContext, SourceMagnitude
from gridforming.system import System


@pytest.mark.parametrize("ctrl,prm", [("ph-lvoc", {}), ("dvoc", {}), ("dvoc", {"phi": "linear"})])
def test_dae_kernels_match_reference_and_fd(rand_case, ctrl, prm):
    case = rand_case(41, n_bus=9, n_conv=4)
    sysm = System(case, ctrl, prm)
    ctx = EventContext(sysm, sysm.x0, 0.1)
    SourceMagnitude(0.1, 0.7).apply(ctx)
    ConverterTrip(0.1, case.converters.names[-1]).apply(ctx)
    sysm.set_network(ctx.net_state)
    form = DaeForm(sysm)
    rng = np.random.default_rng(3)
    x = sysm.x0 * (1 + 0.03 * rng.normal(size=sysm.nx))
    z = sysm.dae_state(0.3, x) + 0.01 * rng.normal(size=form.n) * np.r_[np.zeros(sysm.nx),
                                                                        np.ones(form.n - sysm.nx)]
    assert np.allclose(form.residual(0.3, z), sysm.dae_residual(0.3, z), atol=1e-12)
    J = form.jacobian(0.3, z).toarray()
    eps = 1e-6
    Jfd = np.column_stack([(form.residual(0.3, z + eps * e) - form.residual(0.3, z - eps * e))
                           / (2 * eps) for e in np.eye(form.n)])
    assert np.max(np.abs(J - Jfd)) / max(np.max(np.abs(Jfd)), 1.0) < 1e-6
    # consistent algebraic part: the network rows vanish at dae_state(x)
    z0 = sysm.dae_state(0.3, x)
    assert np.max(np.abs(form.residual(0.3, z0)[sysm.nx:])) < 1e-10
    assert np.array_equal(form.mass_diag[: sysm.nx], np.ones(sysm.nx))


def test_dae_form_with_extra_controller_states(rand_case):
    """ph15 in hysteresis mode has a third state: the compiled DAE Jacobian holds its blocks."""
    case = rand_case(42, n_bus=7, n_conv=3)
    sysm = System(case, "ph15", {"s_q_mode": "hysteresis", "hyst_h": 1.0, "hyst_tau": 2e-3})
    form = DaeForm(sysm)
    rng = np.random.default_rng(5)
    x = sysm.x0 + 0.03 * rng.normal(size=sysm.nx)
    x[sysm.sa.off + 2] = rng.uniform(-0.3, 0.3, case.n_conv)
    z = sysm.dae_state(0.2, x)
    J = form.jacobian(0.2, z).toarray()
    eps = 1e-6
    Jfd = np.column_stack([(form.residual(0.2, z + eps * e) - form.residual(0.2, z - eps * e))
                           / (2 * eps) for e in np.eye(form.n)])
    assert np.max(np.abs(J - Jfd)) / max(np.max(np.abs(Jfd)), 1.0) < 1e-6
    assert np.allclose(sysm.jac_dae(0.2, x).toarray(), J, atol=1e-10)
