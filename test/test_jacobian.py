"""Broyden / modified-projection update (eqs. 5–6) and the damped pseudo-inverse."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.control.jacobian import broyden_update, damped_pinv


def test_update_recovers_true_jacobian_of_linear_plant():
    rng = np.random.default_rng(3)
    J_true = np.array([[0.5, 0.9], [-0.02, 0.03]])
    J = 1.5 * J_true + np.array([[0.1, -0.2], [0.01, 0.0]])
    for _ in range(400):
        v = rng.normal(0.0, 3.0, 2)
        J = broyden_update(J, J_true @ v, v, eta=0.5, mu=0.1)
    assert np.allclose(J, J_true, atol=1e-6)


def test_update_is_exact_along_v_with_eta_one_and_small_mu():
    J = np.eye(2)
    v = np.array([2.0, -1.0])
    fdot = np.array([0.3, 0.7])
    J1 = broyden_update(J, fdot, v, eta=1.0, mu=1e-12)
    assert J1 @ v == pytest.approx(fdot, abs=1e-9)
    # Directions orthogonal to v are untouched (the projection in "modified projection").
    w = np.array([1.0, 2.0])
    assert J1 @ w == pytest.approx(J @ w)


def test_mu_bounds_the_step_for_tiny_v():
    J = np.eye(2)
    v = np.array([1e-6, 0.0])
    noisy = np.array([0.5, 0.5])  # pixel noise over an almost-still arm
    J1 = broyden_update(J, noisy, v, eta=1.0, mu=1.0)
    assert np.max(np.abs(J1 - J)) < 1e-5


def test_bad_arguments():
    with pytest.raises(InvalidInputError):
        broyden_update(np.eye(2), np.zeros(2), np.zeros(2), eta=1.5, mu=1.0)
    with pytest.raises(InvalidInputError):
        broyden_update(np.eye(2), np.array([np.nan, 0]), np.ones(2), eta=0.5, mu=1.0)
    with pytest.raises(InvalidInputError):
        broyden_update(np.eye(2), np.zeros(3), np.ones(2), eta=0.5, mu=1.0)
    with pytest.raises(InvalidInputError):
        damped_pinv(np.zeros((2, 2)), 0.0)


@given(st.lists(st.floats(-10, 10), min_size=4, max_size=4))
def test_damped_pinv_tends_to_inverse(vals):
    J = np.array(vals).reshape(2, 2) + 3 * np.eye(2)
    if abs(np.linalg.det(J)) < 1e-2:
        return
    assert damped_pinv(J, 1e-9) == pytest.approx(np.linalg.inv(J), rel=1e-5, abs=1e-6)


def test_damping_bounds_the_inverse_of_a_rank_one_jacobian():
    J = np.array([[1.0, 2.0], [2.0, 4.0]])
    rho = 0.1
    P = damped_pinv(J, rho)
    # |J^+| <= 1 / (2 rho) for any J (max of sigma / (sigma^2 + rho^2)).
    assert np.linalg.norm(P, 2) <= 1 / (2 * rho) + 1e-12
