"""The wheel-load formula as a casadi Function, with its Jacobians.

``build_load_function`` evaluates the SAME triple function as the numpy path
(:func:`tipguard.physics.loads.load_triples`, eqs. 59-61 split into the 11 terms of eqs. 64-111)
on casadi SX symbols, applies the fixed map A of eqs. 57-58, and differentiates with
casadi's algorithmic differentiation. There is no second copy of the formula here.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from tipguard.errors import ValidationError
from tipguard.physics.loads import N_TERMS, load_triples
from tipguard.physics.machine import Machine

#: Input names and sizes of the "tof" Function.
LOAD_FUNCTION_INPUTS: tuple[tuple[str, int], ...] = (
    ("orientation", 3),
    ("xi", 3),
    ("xi_dot", 3),
    ("wrench", 6),
)
#: Output names of the "tof" Function.
LOAD_FUNCTION_OUTPUTS: tuple[str, ...] = (
    "tof",
    "terms",
    "d_orientation",
    "d_xi",
    "d_xi_dot",
    "d_wrench",
)


def _symbolic_loads(
    machine: Machine,
) -> tuple[list[ca.SX], ca.SX, ca.SX]:
    """Inputs [orientation, xi, xi_dot, wrench], tof (4×1) and terms (4×11) as SX."""
    if not isinstance(machine, Machine):
        raise ValidationError("machine", machine, "a tipguard.Machine")
    inputs = [ca.SX.sym(name, size) for name, size in LOAD_FUNCTION_INPUTS]
    orientation, xi, xi_dot, wrench = inputs
    c = machine.load_constants
    triples = load_triples(c, orientation, xi, xi_dot, wrench, ca)
    b = ca.SX(N_TERMS, 3)
    for k, triple in enumerate(triples):
        for j, value in enumerate(triple):
            if not (isinstance(value, float) and value == 0.0):
                b[k, j] = value
    terms = ca.mtimes(ca.DM(np.asarray(c.load_map_t)), b.T)  # (4, 11): ζ_i,k = (A^T b_k)_i
    tof = ca.sum2(terms)
    return inputs, tof, terms


def build_load_function(machine: Machine) -> ca.Function:
    """casadi Function "tof" of the wheel loads and their Jacobians for one machine.

    Inputs (name: size): "orientation": 3 = (Φ, Θ, Ψ) [rad]; "xi": 3 = (v_x, v_y, ψ̇)
    [m/s, m/s, rad/s]; "xi_dot": 3 = (v̇_x, v̇_y, ψ̈); "wrench": 6 = (f_x, f_y, f_z, m_x,
    m_y, m_z) of the arm on the chassis at B_M in {B_C} axes [N, N·m].

    Outputs: "tof": 4 loads FL, FR, RR, RL [N] (eqs. 64-67); "terms": 4×11 ζ_i,k [N]
    (eqs. 68-111, any D); "d_orientation": 4×3, "d_xi": 4×3, "d_xi_dot": 4×3,
    "d_wrench": 4×6, the Jacobians of "tof" (casadi algorithmic differentiation).

    Call it with positional numpy arrays or by keyword, e.g.
    ``f(orientation=..., xi=..., xi_dot=..., wrench=...)["tof"]``; ``f.map(n)`` batches.
    The Function (an SXFunction) is cached per machine value; casadi Functions are
    immutable, so sharing it is safe.
    """
    if not isinstance(machine, Machine):
        raise ValidationError("machine", machine, "a tipguard.Machine")
    return _build_load_function(machine)


@lru_cache(maxsize=32)
def _build_load_function(machine: Machine) -> ca.Function:
    inputs, tof, terms = _symbolic_loads(machine)
    jacobians = [ca.jacobian(tof, x) for x in inputs]
    return ca.Function(
        "tof",
        inputs,
        [tof, terms, *jacobians],
        [name for name, _ in LOAD_FUNCTION_INPUTS],
        list(LOAD_FUNCTION_OUTPUTS),
    )


def build_sigma_function(machine: Machine, one_sided: bool = False) -> ca.Function:
    """casadi Function "sigma": σ of eq. 114 (or the one-sided σ_below) and its gradients.

    σ = ½ Σ_i (TOF_i - TOF_i,opt)² (eqs. 113-114); with ``one_sided`` the residual is
    min(0, TOF_i - TOF_i,opt), so only loads below target are penalised (see
    :func:`tipguard.physics.cost.sigma_below`).

    Inputs: the four inputs of :func:`build_load_function` plus "tof_opt": 4 [N].
    Outputs: "sigma" [N²], "tof": 4 [N], "d_xi": 1×3, "d_xi_dot": 1×3, "d_wrench": 1×6
    (gradients as rows).
    """
    inputs, tof, _ = _symbolic_loads(machine)
    tof_opt = ca.SX.sym("tof_opt", 4)
    residual = tof - tof_opt
    if one_sided:
        residual = ca.fmin(residual, 0.0)
    sigma = 0.5 * ca.sumsqr(residual)
    grads = [ca.jacobian(sigma, x) for x in inputs[1:]]
    return ca.Function(
        "sigma_below" if one_sided else "sigma",
        [*inputs, tof_opt],
        [sigma, tof, *grads],
        [*(name for name, _ in LOAD_FUNCTION_INPUTS), "tof_opt"],
        ["sigma", "tof", "d_xi", "d_xi_dot", "d_wrench"],
    )
