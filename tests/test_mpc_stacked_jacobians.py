"""tof_mpc's affine loads contract the stacked wrench Jacobians as each block alone.

``affine_loads`` contracts ∂TOF/∂F with [∂F/∂ξ, ∂F/∂q, ∂F/∂q̇, ∂F/∂ξ̇] side by side in
one ``einsum`` (∂F/∂q̈ alone, in the memory layout the arm model gives it, on which the
contraction's summation order depends). The L and c it builds are compared here, byte
for byte, with the same formula contracting every block on its own; that the model is
the loads' first-order expansion is checked against finite differences in
``test_tof_mpc``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tipguard.control.base import ControllerContext, Cycle, angles_from_rotation
from tipguard.control.load_model import LoadModel
from tipguard.control.mpc import TofMpc, TofMpcConfig
from tipguard.control.mpc.linear_model import affine_loads
from tipguard.control.testing import make_observation
from tipguard.models import load_arm
from tipguard.observation import Command
from tipguard.physics.orientation import rotation_ground_from_chassis

#: arm slewed to the front-left, payload 350 kg (the critical posture of test_tof_mpc)
CRITICAL_Q = np.array([0.785, 0.26, -0.44, 0.3])


@pytest.fixture(scope="module")
def models():
    from tipguard.models.mjcf import machine_from_model

    return machine_from_model(), load_arm()


def make_mpc(models, nodes: int) -> TofMpc:
    machine, arm = models
    cfg = TofMpcConfig(tof_min=(500.0,) * 4, tof_opt=(1500.0,) * 4,
                       arm_linearisation_nodes=nodes)
    return TofMpc(cfg, ControllerContext(machine, arm, 0.01, LoadModel(machine)))


def cycle_at(q: np.ndarray, rotation: np.ndarray) -> Cycle:
    obs = make_observation(0.0, rotation=rotation, arm_q=q, payload_mass=350.0)
    return Cycle(obs, Command([0.5, 0, 0], [0.2, 0, 0, 0.1]),
                 Command([0.3, 0.1, 0.2], [0.1, 0.05, -0.1, 0.1]),
                 angles_from_rotation(obs.rotation))


def _per_block_loads(horizon, pred, u_ref):
    """L and c of the affine loads with each wrench Jacobian contracted on its own
    (∂TOF/∂F ∂F/∂x per block x), as arrays."""
    n, nu = horizon.n, horizon.nu
    ev, lins = pred.loads, pred.lins
    d_w = ev.d_wrench

    def block(name):
        return np.einsum("kiw,kwc->kic", d_w, np.stack([getattr(lin, name) for lin in lins]))

    g_psi = ev.d_orientation[:, :, 2] + np.einsum(
        "kiw,kw->ki", d_w, np.stack([lin.d_orientation[:, 2] for lin in lins]))
    g_xi, g_q, g_qd = ev.d_xi + block("d_xi"), block("d_q"), block("d_qd")
    sv, sq = horizon.sv, horizon.sq
    lmat = np.zeros((n, 4, n, nu))
    lmat[:, :, :, :3] += g_xi[:, :, None, :] * sv[:, None, :, None]
    lmat[:, :, :, 2] += g_psi[:, :, None] * sq[:, None, :]
    lmat[:, :, :, 3:] += (g_q[:, :, None, :] * sq[:, None, :, None]
                          + g_qd[:, :, None, :] * sv[:, None, :, None])
    idx = np.arange(n)
    lmat[idx, :, idx, :3] += ev.d_xi_dot + block("d_xi_dot")
    lmat[idx, :, idx, 3:] += block("d_qdd")
    flat = lmat.reshape(4 * n, n * nu)
    return flat, ev.tof.reshape(-1) - np.einsum("ij,j->i", flat, u_ref.reshape(-1))


def test_affine_loads_contract_the_stacked_jacobians_as_each_block_alone(models):
    """The wrench Jacobians contracted side by side in one ``einsum`` give the bytes of
    each block contracted alone (the same sums in the same order)."""
    models[1].set_payload(350.0)
    cyc = cycle_at(CRITICAL_Q, rotation_ground_from_chassis(0.05, -0.04, 0.3))
    u = np.random.default_rng(3).normal(size=(10, 7)) * 0.3
    for nodes in (3, 10):
        mpc = make_mpc(models, nodes)
        pred = mpc.predict_loads(cyc, u)
        model = affine_loads(mpc.horizon, pred, u, 0.0, u[0])
        lmat, c = _per_block_loads(mpc.horizon, pred, u)
        assert model.l_mat.tobytes() == lmat.tobytes()
        assert model.c.tobytes() == c.tobytes()
