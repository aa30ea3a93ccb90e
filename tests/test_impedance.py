"""Eq 11: the impedance law, its null space and its damping, on random arms."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cmpx.control import (
    ImpedanceGains,
    critical_damping,
    impedance_torque,
    null_space_projector,
    orientation_error,
    task_inertia,
)

B, N_DOF = 5, 7


@pytest.fixture
def arm():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(B, N_DOF, N_DOF))
    M = A @ np.swapaxes(A, -1, -2) + 0.5 * np.eye(N_DOF)  # SPD inertia
    J = rng.normal(size=(B, 6, N_DOF))
    return rng, M, J


def test_null_space_torque_gives_no_task_acceleration(arm):
    rng, M, J = arm
    Lambda, Minv_Jt = task_inertia(J, M)
    Nproj = null_space_projector(J, Lambda, Minv_Jt)
    tau = rng.normal(size=(B, N_DOF)) * 50.0
    def task_acceleration(torque):
        return np.einsum("bij,bj->bi", J, np.linalg.solve(M, torque[..., None])[..., 0])

    task_acc = task_acceleration(np.einsum("bij,bj->bi", Nproj, tau))
    free_acc = task_acceleration(tau)
    assert np.max(np.abs(task_acc)) < 1e-10 * np.max(np.abs(free_acc))
    # a projector, and task forces do not leak into it
    assert np.allclose(Nproj @ Nproj, Nproj, atol=1e-9)
    assert np.allclose(Nproj @ np.swapaxes(J, -1, -2), 0.0, atol=1e-9)


def test_critical_damping_reduces_to_two_zeta_sqrt_mk():
    m, k, zeta = 3.0, 400.0, 0.7
    Lambda = np.broadcast_to(m * np.eye(6), (2, 6, 6))
    K_d = critical_damping(Lambda, np.full(6, k), zeta)
    assert np.allclose(K_d, 2 * zeta * np.sqrt(m * k) * np.eye(6))


def test_critical_damping_is_symmetric_positive_definite(arm):
    _, M, J = arm
    Lambda, _ = task_inertia(J, M)
    K_d = critical_damping(Lambda, ImpedanceGains(500.0, 30.0).stiffness, 1.0)
    assert np.allclose(K_d, np.swapaxes(K_d, -1, -2))
    assert np.all(np.linalg.eigvalsh(K_d) > 0)


@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.3, 2.0, 3.1])
def test_orientation_error_is_the_rotation_vector(angle):
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    R = Rotation.from_euler("xyz", [0.2, -0.4, 1.0]).as_matrix()
    R_d = Rotation.from_rotvec(angle * axis).as_matrix() @ R
    e = orientation_error(R_d[None], R[None])[0]
    assert np.allclose(e, angle * axis, atol=1e-9)


def test_eq11_terms_and_saturation(arm):
    rng, M, J = arm
    gains = ImpedanceGains(kp_pos=500.0, kp_rot=30.0, damping_ratio=1.0, ki=0.0, kn=2.0)
    e = rng.normal(size=(B, 6)) * 1e-2
    e_dot = np.zeros((B, 6))
    q_dot = rng.normal(size=(B, N_DOF))
    tau_f = np.zeros((B, N_DOF))
    tau_f[0, 6] = 1e4  # one joint far past its limit
    limit = np.array([176, 176, 100, 100, 100, 38, 38.0])
    out = impedance_torque(gains, J, M, e, e_dot, np.zeros((B, 6)), q_dot, tau_f, limit)
    expected_task = np.einsum("bji,bj->bi", J, gains.stiffness * e)
    assert np.allclose(out.tau_task, expected_task)
    assert out.tau_u[0, 6] == 38.0 and out.saturated[0, 6]
    assert np.all(np.abs(out.tau_u) <= limit)
    unsat = ~out.saturated
    total = out.tau_task + out.tau_null + tau_f
    assert np.allclose(out.tau_u[unsat], total[unsat])
    # the null-space damping removes energy from the self-motion
    assert np.all(np.einsum("bi,bi->b", out.tau_null, q_dot) <= 1e-12)


def test_batched_equals_one_at_a_time(arm):
    rng, M, J = arm
    gains = ImpedanceGains(kp_pos=300.0, kp_rot=20.0)
    args = [rng.normal(size=(B, 6)) * 1e-2 for _ in range(3)]
    q_dot, tau_f = rng.normal(size=(B, N_DOF)), rng.normal(size=(B, N_DOF))
    limit = np.full(N_DOF, 1e3)
    whole = impedance_torque(gains, J, M, *args, q_dot, tau_f, limit).tau_u
    for b in range(B):
        one = impedance_torque(gains, J[b:b + 1], M[b:b + 1], *(a[b:b + 1] for a in args),
                               q_dot[b:b + 1], tau_f[b:b + 1], limit).tau_u
        assert np.allclose(one[0], whole[b], rtol=1e-12, atol=1e-10)


def test_gains_are_validated():
    with pytest.raises(ValueError, match="kp_pos"):
        ImpedanceGains(kp_pos=0.0, kp_rot=1.0)
    with pytest.raises(ValueError, match="kn"):
        ImpedanceGains(kp_pos=1.0, kp_rot=1.0, kn=-1.0)
