"""The analytic wheel loads a controller evaluates: ``LoadModel`` and ``LoadEvaluation``.

TOF_i = ^{T_i}f_z (Petrović & Mattila 2022, eqs. 64-111, 112) and its Jacobians w.r.t.
orientation (φ, θ, ψ), ξ, ξ̇ and the arm wrench ^{B_M}F (eq. 62), at one or many points,
through the casadi Function of ``tipguard.physics.symbolic.build_load_function`` or the
numpy formula. Loads in [N]; wheel order FL, FR, RR, RL (docs/CONVENTIONS.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tipguard.errors import ValidationError
from tipguard.physics.loads import (
    load_triples,
    totals_from_triples,
    wheel_load_jacobians,
    wheel_loads,
)
from tipguard.physics.orientation import gravity_row
from tipguard.physics.state import ChassisState
from tipguard.physics.symbolic import build_load_function

FloatArray = NDArray[np.float64]

N_WHEELS = 4


@dataclass(frozen=True)
class LoadEvaluation:
    """Wheel loads and their Jacobians at one or more points (leading batch axis optional).

    Attributes:
        tof: TOF_i = ^{T_i}f_z (eq. 112) [N], (..., 4).
        terms: ζ_{i,j} (eqs. 68-111) [N], (..., 4, 11).
        d_orientation: ∂TOF/∂(φ, θ, ψ) [N/rad], (..., 4, 3).
        d_xi: ∂TOF/∂ξ, (..., 4, 3).
        d_xi_dot: ∂TOF/∂ξ̇, (..., 4, 3).
        d_wrench: ∂TOF/∂^{B_M}F, (..., 4, 6).
    """

    tof: FloatArray
    terms: FloatArray
    d_orientation: FloatArray
    d_xi: FloatArray
    d_xi_dot: FloatArray
    d_wrench: FloatArray


class _FunctionBuffer:
    """Zero-copy evaluation of a casadi Function (``Function.buffer``): preallocated
    argument and result arrays the Function reads and writes in place."""

    def __init__(self, function: Any) -> None:
        self.kernel = None
        if not hasattr(function, "buffer"):  # an older casadi: plain calls
            return
        self.buffer, self.kernel = function.buffer()
        self.args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.results = [np.zeros(function.nnz_out(j)) for j in range(function.n_out())]
        for i, arr in enumerate(self.args):
            self.buffer.set_arg(i, memoryview(arr))
        for j, arr in enumerate(self.results):
            self.buffer.set_res(j, memoryview(arr))
        #: per result: (rows, cols) and, for a sparse one, its nonzeros' (rows, cols)
        self.shapes = [function.size_out(j) for j in range(function.n_out())]
        self.patterns: list[tuple[np.ndarray, np.ndarray] | None] = []
        for j in range(function.n_out()):
            sparsity = function.sparsity_out(j)
            if sparsity.is_dense():
                self.patterns.append(None)
            else:
                rows, cols = sparsity.get_triplet()
                self.patterns.append((np.asarray(rows), np.asarray(cols)))

    def evaluate(self, inputs: tuple[FloatArray, ...]) -> list[FloatArray]:
        """Results for inputs (n, k) each (row-major (n, k) is the Function's
        column-major (k, n)), as fresh C-ordered (rows, cols) arrays."""
        for arg, x in zip(self.args, inputs, strict=True):
            arg[:] = x.reshape(-1)
        self.kernel()
        out = []
        for res, (r, c), pattern in zip(self.results, self.shapes, self.patterns, strict=True):
            if pattern is None:
                out.append(np.ascontiguousarray(res.reshape(c, r).T))
            else:
                full = np.zeros((r, c))
                full[pattern] = res
                out.append(full)
        return out


class LoadModel:
    """The analytic loads of a machine, with their Jacobians, at one or many points.

    Backends (same formula, eqs. 57-111):

    - ``"casadi"``: the Function "tof" of ``tipguard.physics.symbolic.build_load_function``
      (values and exact Jacobians; a horizon of N nodes is one ``map`` call);
    - ``"numpy"``: ``tipguard.physics.loads.wheel_loads`` / ``wheel_load_jacobians`` (analytic
      ∂/∂ξ, ∂/∂ξ̇, ∂/∂wrench) and central differences for ∂/∂(φ, θ, ψ);
    - ``"auto"``: casadi when ``tipguard.physics.symbolic`` is importable, else numpy.
    """

    def __init__(self, machine: Any, function: Any = None, backend: str = "auto",
                 fast_single: bool = True) -> None:
        if backend not in ("auto", "casadi", "numpy"):
            raise ValidationError("backend", backend, "'auto', 'casadi' or 'numpy'")
        self.machine = machine
        self.fast_single = bool(fast_single)
        self.function = function
        if function is None and backend in ("auto", "casadi"):
            self.function = build_load_function(machine)
        self.backend = "casadi" if self.function is not None else "numpy"
        self._maps: dict[int, Any] = {}
        self._buffers: dict[int, _FunctionBuffer] = {}

    def _mapped(self, n: int) -> Any:
        f = self._maps.get(n)
        if f is None:
            f = self.function if n == 1 else self.function.map(n)
            self._maps[n] = f
        return f

    def _call(self, n: int, inputs: tuple[FloatArray, ...]) -> list[Any]:
        """The mapped Function's outputs at n points (inputs (n, ·) each) as C-ordered
        arrays, the values of a plain call (``f(o.T, ξ.T, ξ̇.T, F.T)``) without its
        conversions: the arguments and results live in buffers the Function reads and
        writes directly (casadi's ``Function.buffer``)."""
        entry = self._buffers.get(n)
        if entry is None:
            entry = self._buffers[n] = _FunctionBuffer(self._mapped(n))
        if entry.kernel is None:
            return list(self._mapped(n)(*(x.T for x in inputs)))
        return entry.evaluate(inputs)

    def _build_fast(self) -> None:
        """Constants of the single-point path. ∂TOF/∂ξ̇ and ∂TOF/∂F are constant, ∂TOF/∂ξ
        is affine in ξ (eqs. 92-111) and TOF is affine in the gravity row r_3 =
        (r31, r32, r33) of eq. 8 (eqs. 68-71, 59-61): all tabulated once from the formula."""
        basis = np.vstack([np.zeros(3), np.eye(3)])
        jac = wheel_load_jacobians(self.machine, ChassisState.from_vectors(
            np.zeros((4, 3)), basis, np.zeros((4, 3))), np.zeros((4, 6)))
        d_xi = np.asarray(jac.d_xi)
        self._d_xi0 = d_xi[0].copy()
        self._d_xi_lin = d_xi[1:] - d_xi[0][None, :, :]  # (3, 4, 3) per unit ξ_c
        self._d_xi_dot = np.asarray(jac.d_xi_dot)[0].copy()
        self._d_wrench = np.asarray(jac.d_wrench)[0].copy()
        angles = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0], [0.2, -0.25, 0.7]])
        r3 = np.array([gravity_row(*a, ops=np) for a in angles], dtype=float)
        tof = np.asarray(wheel_loads(self.machine, ChassisState.from_vectors(
            angles, np.zeros((4, 3)), np.zeros((4, 3))), np.zeros((4, 6))).total)
        design = np.hstack([r3, np.ones((4, 1))])
        coef = np.linalg.solve(design, tof)  # (4 points) → TOF = r3 @ K^T + c, exact
        self._d_r3 = coef[:3].T  # (4 wheels, 3)

    def _fast_triples(self, o: Any, xi: Any, xi_dot: Any,
                      wrench: Any) -> tuple[list[float], tuple[Any, ...]] | None:
        """TOF (eqs. 59-61, 112) as 4 floats and the 11 float triples b_k (eq. 58) of one
        point, through ``tipguard.physics.loads.load_triples`` with ``math`` (the same formula and
        summation order as ``wheel_loads``' scalar path). None when any input is not
        finite: the caller then takes ``wheel_loads``, which raises its ValidationError."""
        o_l = o if type(o) is list else o.tolist()
        x_l = xi if type(xi) is list else xi.tolist()
        xd_l = xi_dot if type(xi_dot) is list else xi_dot.tolist()
        w_l = wrench if type(wrench) is list else wrench.tolist()
        if not math.isfinite(sum(o_l) + sum(x_l) + sum(xd_l) + sum(w_l)):
            return None
        c = self.machine.load_constants
        triples = load_triples(c, tuple(o_l), tuple(x_l), tuple(xd_l), tuple(w_l), math)
        return totals_from_triples(c, triples), triples

    def _slow_loads(self, o: FloatArray, xi: FloatArray, xi_dot: FloatArray,
                    wrench: FloatArray) -> Any:

        phi, theta, psi = (float(v) for v in o)
        return wheel_loads(self.machine, ChassisState(phi, theta, psi, *xi.tolist(),
                                                      *xi_dot.tolist()), wrench.tolist())

    @staticmethod
    def _vector(x: Any, n: int) -> FloatArray:
        """``x`` as a float (n,) array (no copy when it already is one)."""
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,):
            return x
        return np.asarray(x, dtype=float).reshape(n)

    def loads_and_terms(self, orientation: Any, xi: Any, xi_dot: Any,
                        wrench: Any) -> tuple[FloatArray, FloatArray]:
        """(TOF (4,), ζ (4, 11)) [N] at one point, without the Jacobians (eqs. 64-112).

        Inputs (3,), (3,), (3,), (6,): arrays, or lists of Python floats (taken as they
        are: the supervisor's own prediction, built from validated floats). The values
        of ``evaluate`` (with ``fast_single = False`` it is ``evaluate``)."""
        if not self.fast_single:
            ev = self.evaluate(orientation, xi, xi_dot, wrench)
            return ev.tof, ev.terms
        if (type(orientation) is list and type(xi) is list and type(xi_dot) is list
                and type(wrench) is list):
            fast = self._fast_triples(orientation, xi, xi_dot, wrench)
            if fast is not None:
                total, triples = fast
                c = self.machine.load_constants
                return np.array(total), c.load_map_t @ np.array(triples, dtype=float).T
            orientation, xi, xi_dot, wrench = (np.array(v, dtype=float)
                                               for v in (orientation, xi, xi_dot, wrench))
        o, x = self._vector(orientation, 3), self._vector(xi, 3)
        xd, w = self._vector(xi_dot, 3), self._vector(wrench, 6)
        fast = self._fast_triples(o, x, xd, w)
        if fast is None:
            loads = self._slow_loads(o, x, xd, w)
            return (np.asarray(loads.total, dtype=float),
                    np.asarray(loads.terms, dtype=float))
        total, triples = fast
        c = self.machine.load_constants
        return np.array(total), c.load_map_t @ np.array(triples, dtype=float).T

    def tof(self, orientation: Any, xi: Any, xi_dot: Any, wrench: Any) -> FloatArray:
        """TOF (4,) [N] at one point: ``loads_and_terms`` without ζ (the same values; on
        lists of Python floats the scalar formula's totals alone)."""
        if (self.fast_single and type(orientation) is list and type(xi) is list
                and type(xi_dot) is list and type(wrench) is list):
            fast = self._fast_triples(orientation, xi, xi_dot, wrench)
            if fast is not None:
                return np.array(fast[0])
        return self.loads_and_terms(orientation, xi, xi_dot, wrench)[0]

    def _jacobians_fast(self, phi: float, theta: float, psi: float,
                        xi: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(∂TOF/∂(φ, θ, ψ), ∂TOF/∂ξ) (4, 3) each, from the tabulated constants."""
        # ∂r_3/∂(φ, θ, ψ), r_3 the third row of R_y(θ) R_x(φ) R_z(ψ) (eq. 8):
        # r31 = −sθ cψ + cθ sφ sψ,  r32 = sθ sψ + cθ sφ cψ,  r33 = cθ cφ
        cp, sp = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cs, ss = math.cos(psi), math.sin(psi)
        dr3 = np.array([
            [ct * cp * ss, -st * sp * ss - ct * cs, st * ss + ct * sp * cs],
            [ct * cp * cs, -st * sp * cs + ct * ss, st * cs - ct * sp * ss],
            [-ct * sp, -st * cp, 0.0],
        ])
        d_xi = self._d_xi0 + np.einsum("c,cij->ij", xi, self._d_xi_lin)
        return np.einsum("ik,kj->ij", self._d_r3, dr3), d_xi

    def _evaluate_fast(self, o: FloatArray, xi: FloatArray, xi_dot: FloatArray,
                       wrench: FloatArray) -> LoadEvaluation:
        if not hasattr(self, "_d_xi0"):
            self._build_fast()
        tof, terms = self.loads_and_terms(o, xi, xi_dot, wrench)
        d_or, d_xi = self._jacobians_fast(float(o[0]), float(o[1]), float(o[2]), xi)
        return LoadEvaluation(tof, terms, d_or, d_xi, self._d_xi_dot, self._d_wrench)

    def evaluate_tof(self, orientation: Any, xi: Any, xi_dot: Any,
                     wrench: Any) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                                           FloatArray]:
        """(TOF, ∂TOF/∂(φ, θ, ψ), ∂TOF/∂ξ, ∂TOF/∂ξ̇, ∂TOF/∂F) at one point, without ζ:
        the values of ``evaluate`` (same formula, same tabulated Jacobians)."""
        if not self.fast_single:
            ev = self.evaluate(orientation, xi, xi_dot, wrench)
            return ev.tof, ev.d_orientation, ev.d_xi, ev.d_xi_dot, ev.d_wrench
        if not hasattr(self, "_d_xi0"):
            self._build_fast()
        o, x = self._vector(orientation, 3), self._vector(xi, 3)
        xd, w = self._vector(xi_dot, 3), self._vector(wrench, 6)
        fast = self._fast_triples(o, x, xd, w)
        tof = (np.asarray(self._slow_loads(o, x, xd, w).total, dtype=float) if fast is None
               else np.array(fast[0]))
        d_or, d_xi = self._jacobians_fast(float(o[0]), float(o[1]), float(o[2]), x)
        return tof, d_or, d_xi, self._d_xi_dot, self._d_wrench

    def evaluate(self, orientation: Any, xi: Any, xi_dot: Any, wrench: Any) -> LoadEvaluation:
        """Loads at one point; inputs (3,), (3,), (3,), (6,).

        A single point takes the numpy formula (``tipguard.physics.loads.wheel_loads``, scalar
        fast path) with tabulated Jacobians (``_build_fast``): several times cheaper
        than a casadi call with its array conversions; the tests check both agree.
        """
        o = np.asarray(orientation, dtype=float).reshape(3)
        x = np.asarray(xi, dtype=float).reshape(3)
        xd = np.asarray(xi_dot, dtype=float).reshape(3)
        w = np.asarray(wrench, dtype=float).reshape(6)
        if self.fast_single:
            return self._evaluate_fast(o, x, xd, w)
        ev = self.evaluate_many(o.reshape(1, 3), x.reshape(1, 3), xd.reshape(1, 3),
                                w.reshape(1, 6))
        return LoadEvaluation(*(getattr(ev, f.name)[0] for f in fields(LoadEvaluation)))

    def evaluate_many(self, orientation: Any, xi: Any, xi_dot: Any,
                      wrench: Any) -> LoadEvaluation:
        """Loads at n points; inputs (n,3), (n,3), (n,3), (n,6); outputs with leading n."""
        o = np.asarray(orientation, dtype=float).reshape(-1, 3)
        xi = np.asarray(xi, dtype=float).reshape(-1, 3)
        xi_dot = np.asarray(xi_dot, dtype=float).reshape(-1, 3)
        wrench = np.asarray(wrench, dtype=float).reshape(-1, 6)
        if self.backend == "numpy":
            return self._numpy_many(o, xi, xi_dot, wrench)
        n = o.shape[0]
        out = self._call(n, (o, xi, xi_dot, wrench))
        tof = np.asarray(out[0], dtype=float).reshape(N_WHEELS, n).T

        def blocks(m: Any, cols: int) -> FloatArray:
            a = np.asarray(m, dtype=float)
            if a.shape == (N_WHEELS, cols * n):
                return a.reshape(N_WHEELS, n, cols).transpose(1, 0, 2)
            if a.shape == (N_WHEELS * cols, n):  # stacked column
                return a.T.reshape(n, N_WHEELS, cols)
            if a.shape == (cols, N_WHEELS * n):  # transposed blocks
                return a.reshape(cols, n, N_WHEELS).transpose(1, 2, 0)
            raise ValueError(f"unexpected casadi output shape {a.shape} for n={n}")

        return LoadEvaluation(
            tof=tof,
            terms=blocks(out[1], 11),
            d_orientation=blocks(out[2], 3),
            d_xi=blocks(out[3], 3),
            d_xi_dot=blocks(out[4], 3),
            d_wrench=blocks(out[5], 6),
        )

    def _numpy_many(self, o: FloatArray, xi: FloatArray, xi_dot: FloatArray,
                    wrench: FloatArray) -> LoadEvaluation:

        n = o.shape[0]
        h = 1e-6
        offsets = np.concatenate([np.zeros((1, 3)), h * np.eye(3), -h * np.eye(3)])
        o_all = (o[None, :, :] + offsets[:, None, :]).reshape(-1, 3)
        rep = offsets.shape[0]
        state = ChassisState.from_vectors(o_all, np.tile(xi, (rep, 1)),
                                          np.tile(xi_dot, (rep, 1)))
        loads = wheel_loads(self.machine, state, np.tile(wrench, (rep, 1)))
        total = loads.total.reshape(rep, n, N_WHEELS)
        d_or = ((total[1:4] - total[4:7]) / (2.0 * h)).transpose(1, 2, 0)
        base = ChassisState.from_vectors(o, xi, xi_dot)
        jac = wheel_load_jacobians(self.machine, base, wrench)
        return LoadEvaluation(
            tof=total[0],
            terms=loads.terms.reshape(rep, n, N_WHEELS, -1)[0],
            d_orientation=d_or,
            d_xi=np.asarray(jac.d_xi),
            d_xi_dot=np.asarray(jac.d_xi_dot),
            d_wrench=np.asarray(jac.d_wrench),
        )
