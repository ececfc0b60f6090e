"""σ of eq. 114 and the one-sided σ_below: values and analytic gradients."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from newton_euler import LOAD_INPUTS, MACHINE_PARAMS, random_inputs, random_machine_params
from tipguard import (
    ChassisState,
    Machine,
    ValidationError,
    sigma,
    sigma_below,
    sigma_below_gradients,
    sigma_gradients,
    wheel_loads,
)


def test_sigma_values():
    total = np.array([1000.0, 2000.0, 3000.0, 4000.0])
    assert sigma(total, 2500.0) == pytest.approx(0.5 * (1500**2 + 500**2 + 500**2 + 1500**2))
    assert sigma(total, total) == 0.0
    assert sigma_below(total, 2500.0) == pytest.approx(0.5 * (1500**2 + 500**2))
    assert sigma_below(total, 500.0) == 0.0
    assert sigma_below(total, 5000.0) == pytest.approx(sigma(total, 5000.0))
    per_wheel = np.array([0.0, 2000.0, 0.0, 5000.0])
    assert sigma(total, per_wheel) == pytest.approx(0.5 * (1000**2 + 3000**2 + 1000**2))
    batch = np.stack([total, total + 100.0])
    assert sigma(batch, 2500.0).shape == (2,)


@settings(max_examples=100, deadline=None)
@given(
    total=st.lists(st.floats(-1e5, 1e5), min_size=4, max_size=4),
    opt=st.lists(st.floats(-1e5, 1e5), min_size=4, max_size=4),
)
def test_sigma_below_bounds(total, opt):
    s = sigma(total, opt)
    sb = sigma_below(total, opt)
    assert 0.0 <= sb <= s
    if all(t >= o for t, o in zip(total, opt, strict=True)):
        assert sb == 0.0


@pytest.mark.parametrize("bad", [np.nan, [1.0, 2.0], np.full(4, np.inf), "x"])
def test_bad_tof_opt_raises(bad):
    with pytest.raises(ValidationError) as err:
        sigma(np.ones(4), bad)
    assert err.value.field == "tof_opt"
    with pytest.raises(ValidationError) as err:
        sigma_gradients(Machine.table1(), ChassisState(), None, bad)
    assert err.value.field == "tof_opt"


def _fd_grad(machine, o, xi, xd, w, tof_opt, which, cost):
    base = {"xi": xi, "xi_dot": xd, "wrench": w}
    steps = {"xi": 1e-5, "xi_dot": 1e-5, "wrench": 1e-2}
    x = base[which]
    grad = np.zeros(x.size)
    for k in range(x.size):
        vals = []
        for sgn in (1.0, -1.0):
            a = dict(base)
            a[which] = x.copy()
            a[which][k] += sgn * steps[which]
            total = wheel_loads(
                machine, ChassisState.from_vectors(o, a["xi"], a["xi_dot"]), a["wrench"]
            ).total
            vals.append(cost(total, tof_opt))
        grad[k] = (vals[0] - vals[1]) / (2 * steps[which])
    return grad


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(
    ("grad_fn", "cost"), [(sigma_gradients, sigma), (sigma_below_gradients, sigma_below)]
)
def test_gradients_match_finite_differences(seed, grad_fn, cost):
    rng = np.random.default_rng(seed)
    machine = Machine(**random_machine_params(rng))
    o, xi, xd, w = random_inputs(rng)
    w = 0.1 * w
    state = ChassisState.from_vectors(o, xi, xd)
    total = wheel_loads(machine, state, w).total
    # targets straddling the loads so that σ_below has active and inactive wheels
    tof_opt = total + np.array([500.0, -500.0, 300.0, -300.0])
    g = grad_fn(machine, state, w, tof_opt)
    assert g.value == pytest.approx(cost(total, tof_opt), rel=1e-12)
    np.testing.assert_allclose(g.tof, total)
    for which in ("xi", "xi_dot", "wrench"):
        fd = _fd_grad(machine, o, xi, xd, w, tof_opt, which, cost)
        ours = getattr(g, "d_" + which)
        scale = max(np.max(np.abs(ours)), 1.0)
        assert np.max(np.abs(ours - fd)) <= 1e-6 * scale, which


@settings(max_examples=50, deadline=None)
@given(params=MACHINE_PARAMS, inputs=LOAD_INPUTS, opt=st.floats(-1e4, 1e4))
def test_batched_gradients_equal_single(params, inputs, opt):
    machine = Machine(**params)
    o, xi, xd, w = inputs
    state = ChassisState.from_vectors(o, xi, xd)
    single = sigma_gradients(machine, state, w, opt)
    batch_state = ChassisState.from_vectors(
        np.stack([o, o]), np.stack([xi, xi]), np.stack([xd, xd])
    )
    batch = sigma_gradients(machine, batch_state, np.stack([w, w]), opt)
    for name in ("value", "d_xi", "d_xi_dot", "d_wrench"):
        ref = np.asarray(getattr(single, name))
        # Same maths, different summation order: agree to rounding of the largest entry.
        atol = 1e-12 * max(float(np.max(np.abs(ref))), 1.0)
        np.testing.assert_allclose(getattr(batch, name)[1], ref, rtol=1e-12, atol=atol)


def test_gradient_in_velocity_vanishes_at_zero_yaw_rate():
    """docs/PHYSICS.md: at ψ̇ = 0 a gradient on (v_x, v_y) has no authority."""
    machine = Machine.table1(inertia=[[900, 30, -120], [30, 2000, 40], [-120, 40, 2300]])
    state = ChassisState(phi=0.2, theta=0.1, vx=2.0, vy=-1.0, vx_dot=0.5)
    g = sigma_gradients(machine, state, [1e3, 2e3, -9e3, 1e3, 2e3, 0.0], 8000.0)
    np.testing.assert_array_equal(g.d_xi[:2], 0.0)
    assert abs(g.d_xi[2]) > 0.0 and np.all(np.abs(g.d_xi_dot[:2]) > 0.0)
    assert g.d_wrench[5] == 0.0


def test_sigma_below_zero_gradient_when_all_above_target():
    machine = Machine.table1()
    state = ChassisState(psi_dot=0.3, vx=1.0)
    g = sigma_below_gradients(machine, state, None, 100.0)
    assert g.value == 0.0
    np.testing.assert_array_equal(g.d_xi, 0.0)
    np.testing.assert_array_equal(g.d_wrench, 0.0)
