"""The casadi "tof" Function: same values as numpy, Jacobians vs finite differences."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from newton_euler import random_inputs, random_machine_params
from tipguard import (
    ChassisState,
    Machine,
    ValidationError,
    build_load_function,
    wheel_load_jacobians,
    wheel_loads,
)
from tipguard.physics.symbolic import LOAD_FUNCTION_OUTPUTS, build_sigma_function


def numpy_loads(machine, orientation, xi, xi_dot, wrench):
    return wheel_loads(machine, ChassisState.from_vectors(orientation, xi, xi_dot), wrench)


@pytest.fixture(scope="module", params=[0, 1, 2])
def case(request):
    rng = np.random.default_rng(100 + request.param)
    machine = Machine(**random_machine_params(rng))
    return machine, build_load_function(machine), rng


def test_signature(case):
    _, f, _ = case
    assert f.name() == "tof"
    assert f.name_in() == ["orientation", "xi", "xi_dot", "wrench"]
    assert [f.size1_in(i) for i in range(4)] == [3, 3, 3, 6]
    assert f.name_out() == list(LOAD_FUNCTION_OUTPUTS)
    shapes = [f.size_out(i) for i in range(6)]
    assert shapes == [(4, 1), (4, 11), (4, 3), (4, 3), (4, 3), (4, 6)]


def test_casadi_equals_numpy_on_random_inputs(case):
    machine, f, rng = case
    for _ in range(20):
        o, xi, xd, w = random_inputs(rng)
        out = f(orientation=o, xi=xi, xi_dot=xd, wrench=w)
        loads = numpy_loads(machine, o, xi, xd, w)
        scale = np.max(np.abs(loads.terms))
        assert np.max(np.abs(np.array(out["tof"]).ravel() - loads.total)) <= 1e-12 * scale
        assert np.max(np.abs(np.array(out["terms"]) - loads.terms)) <= 1e-12 * scale


def test_casadi_map_batches(case):
    machine, f, rng = case
    o, xi, xd, w = random_inputs(rng, 16)
    fm = f.map(16)
    tof = np.array(fm(o.T, xi.T, xd.T, w.T)[0])  # (4, 16)
    loads = numpy_loads(machine, o, xi, xd, w)
    np.testing.assert_allclose(tof.T, loads.total, rtol=1e-11, atol=1e-8)


def _central_fd(fun, x, h):
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h[k]
        cols.append((fun(x + e) - fun(x - e)) / (2 * h[k]))
    return np.stack(cols, axis=-1)


def test_jacobians_match_central_finite_differences(case):
    machine, f, rng = case
    for _ in range(5):
        o, xi, xd, w = random_inputs(rng)
        out = f(orientation=o, xi=xi, xi_dot=xd, wrench=w)
        args = {"orientation": o, "xi": xi, "xi_dot": xd, "wrench": w}
        steps = {"orientation": 1e-6, "xi": 1e-5, "xi_dot": 1e-4, "wrench": 1.0}
        for name, x in args.items():

            def fun(v, name=name, args=args):
                a = dict(args)
                a[name] = v
                state = ChassisState.from_vectors(a["orientation"], a["xi"], a["xi_dot"])
                return wheel_loads(machine, state, a["wrench"]).total

            fd = _central_fd(fun, x, np.full(x.size, steps[name]))
            jac = np.array(out["d_" + name])
            scale = max(np.max(np.abs(jac)), 1.0)
            assert np.max(np.abs(jac - fd)) <= 1e-6 * scale, name


def test_casadi_jacobians_equal_analytic_numpy_jacobians(case):
    machine, f, rng = case
    o, xi, xd, w = random_inputs(rng, 8)
    jac = wheel_load_jacobians(machine, ChassisState.from_vectors(o, xi, xd), w)
    for n in range(8):
        out = f(orientation=o[n], xi=xi[n], xi_dot=xd[n], wrench=w[n])
        for name in ("d_xi", "d_xi_dot", "d_wrench", "d_orientation"):
            np.testing.assert_allclose(
                np.array(out[name]), getattr(jac, name)[n], rtol=1e-11, atol=1e-8
            )
        single = wheel_load_jacobians(
            machine, ChassisState.from_vectors(o[n], xi[n], xd[n]), w[n]
        )
        for name in ("d_xi", "d_xi_dot", "d_wrench", "d_orientation"):
            np.testing.assert_allclose(
                getattr(single, name), getattr(jac, name)[n], rtol=1e-12, atol=1e-9
            )


def test_yaw_moment_and_velocity_at_zero_yaw_rate_have_no_authority():
    machine = Machine.table1(inertia=[[900, 30, -120], [30, 2000, 40], [-120, 40, 2300]])
    f = build_load_function(machine)
    out = f(
        orientation=[0.1, 0.2, 0.3], xi=[2.0, -1.0, 0.0], xi_dot=[0.1, 0.2, 0.3], wrench=[1] * 6
    )
    d_xi = np.array(out["d_xi"])
    np.testing.assert_array_equal(d_xi[:, :2], 0.0)  # docs/PHYSICS.md
    np.testing.assert_array_equal(np.array(out["d_wrench"])[:, 5], 0.0)


def test_sigma_function_matches_numpy_cost():
    from tipguard import sigma_below_gradients, sigma_gradients

    rng = np.random.default_rng(5)
    machine = Machine(**random_machine_params(rng))
    tof_opt = np.array([3000.0, 3500.0, 2500.0, 4000.0])
    for one_sided, numpy_fn in ((False, sigma_gradients), (True, sigma_below_gradients)):
        f = build_sigma_function(machine, one_sided=one_sided)
        for _ in range(5):
            o, xi, xd, w = random_inputs(rng)
            w = w * 0.1
            out = f(orientation=o, xi=xi, xi_dot=xd, wrench=w, tof_opt=tof_opt)
            ref = numpy_fn(machine, ChassisState.from_vectors(o, xi, xd), w, tof_opt)
            assert float(out["sigma"]) == pytest.approx(float(ref.value), rel=1e-11)
            for name in ("d_xi", "d_xi_dot", "d_wrench"):
                np.testing.assert_allclose(
                    np.array(out[name]).ravel(), getattr(ref, name), rtol=1e-9, atol=1e-6
                )


def test_build_rejects_non_machine():
    with pytest.raises(ValidationError):
        build_load_function({"m_bc": 1.0})


def test_function_is_sx_and_serialisable(case):
    _, f, _ = case
    assert f.is_a("SXFunction")
    g = ca.Function.deserialize(f.serialize())
    args = [np.full(3, 0.1), np.full(3, 0.2), np.full(3, 0.3), np.arange(6.0)]
    np.testing.assert_allclose(np.array(g(*args)[0]), np.array(f(*args)[0]))


def test_same_triples_on_mx_symbols():
    from tipguard.physics.loads import load_triples

    machine = Machine.table1(inertia=[[900, 30, -120], [30, 2000, 40], [-120, 40, 2300]])
    syms = [ca.MX.sym(n, k) for n, k in (("o", 3), ("xi", 3), ("xd", 3), ("w", 6))]
    triples = load_triples(machine.load_constants, *syms, ops=ca)
    b = ca.vertcat(*[ca.horzcat(*t) for t in triples])  # (11, 3)
    f_mx = ca.Function("b", syms, [b])
    args = [np.array([0.1, -0.2, 0.4]), np.array([1.0, 0.3, 0.2]), np.array([0.2, 0.1, -0.3]),
            np.arange(1.0, 7.0) * 100]  # fmt: skip
    ref = wheel_loads(machine, ChassisState.from_vectors(*args[:3]), args[3]).terms
    terms = machine.load_constants.load_map_t @ np.array(f_mx(*args)).T
    np.testing.assert_allclose(terms, ref, rtol=1e-12, atol=1e-9)


def test_function_cached_per_machine_value():
    a = build_load_function(Machine.table1())
    b = build_load_function(Machine.table1(inertia=np.diag([100.0, 1200.0, 1000.0])))
    assert a is b
    assert build_load_function(Machine.table1(d_split=0.3)) is not a
