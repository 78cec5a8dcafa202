"""The adaptive combined Jacobian: Broyden / modified-projection update and its damped inverse.

``J`` maps the active module's tendon velocities ``v`` (mm/s) to feature rates ``df/dt``
(paper §III-C). The paper writes the update (eqs. 5–6) on ``J_c^+``; dimensionally it acts on the
forward Jacobian (doc/design.md §3), which is what this module updates. Everything here is unit-agnostic:
the servo hands in features already scaled to comparable magnitudes.
"""

from __future__ import annotations

import numpy as np

from origami_arm_vs.errors import InvalidInputError


def broyden_update(J: np.ndarray, fdot: np.ndarray, v: np.ndarray, eta: float, mu: float) -> np.ndarray:
    """One modified-projection step, eqs. (5)–(6) in their forward-Jacobian reading::

        J(n+1) = J(n) + eta (fdot - J(n) v) v^T / (mu + |v|^2)

    ``fdot`` is the measured feature rate over the interval in which ``v`` was applied; ``eta`` in
    [0, 1] is the step size, ``mu`` > 0 keeps the step bounded when ``|v|`` is small (choose it
    against the typical ``|v|^2``, doc/design.md §3). Returns a new array.
    """
    J = np.asarray(J, dtype=float)
    fdot = np.asarray(fdot, dtype=float).reshape(-1)
    v = np.asarray(v, dtype=float).reshape(-1)
    if J.shape != (fdot.size, v.size):
        raise InvalidInputError(f"Jacobian shape {J.shape} does not match fdot {fdot.size}, v {v.size}")
    if not (0.0 <= eta <= 1.0) or not mu > 0.0:
        raise InvalidInputError(f"need 0 <= eta <= 1 and mu > 0, got eta={eta}, mu={mu}")
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(fdot)) and np.all(np.isfinite(v))):
        raise InvalidInputError("Jacobian update inputs must be finite")
    residual = fdot - J @ v
    return J + eta * np.outer(residual, v) / (mu + float(v @ v))


def project_to_bounds(J: np.ndarray, J0: np.ndarray, low: float, high: float) -> np.ndarray:
    """The "projection" of the modified projection algorithm: keep every entry of ``J`` on the
    side of zero its initial guess ``J0`` is on, and within ``[low, high]`` times its magnitude.

    The signs are rig facts that hold over the whole workspace (lengthening any tendon lengthens
    the module; lengthening tendon 1 bends away from it), but a few noisy updates at a short,
    barely observable module can flip an estimate — after which the servo drives the arm the wrong
    way at full speed. Entries whose guess is exactly 0 are left free.
    """
    J = np.asarray(J, dtype=float)
    J0 = np.asarray(J0, dtype=float)
    if not 0.0 < low <= 1.0 <= high:
        raise InvalidInputError(f"Jacobian bounds need 0 < low <= 1 <= high, got {low}, {high}")
    mag = np.abs(J0)
    sign = np.sign(J0)
    clipped = sign * np.clip(sign * J, low * mag, high * mag)
    return np.where(J0 == 0.0, J, clipped)


def damped_pinv(J: np.ndarray, rho: float) -> np.ndarray:
    """Damped pseudo-inverse ``J^T (J J^T + rho^2 I)^-1`` (doc/design.md §3).

    ``rho`` bounds the command near a singular ``J`` (e.g. one collapsed to rank 1) instead of
    letting it blow up; at ``rho = 0`` this is the plain right pseudo-inverse.
    """
    J = np.asarray(J, dtype=float)
    if not np.all(np.isfinite(J)):
        raise InvalidInputError("Jacobian must be finite")
    m = J.shape[0]
    if J.shape == (2, 2):
        # The module servo's case, every control cycle: J^T (J J^T + rho^2 I)^-1 in closed form, in
        # floats (numpy's and LAPACK's per-call costs were more than the arithmetic; equal to round-off).
        (j00, j01), (j10, j11) = J.tolist()
        r2 = rho * rho
        a00, a01, a11 = j00 * j00 + j01 * j01 + r2, j00 * j10 + j01 * j11, j10 * j10 + j11 * j11 + r2
        det = a00 * a11 - a01 * a01
        if det == 0.0:
            raise InvalidInputError("Jacobian is singular and rho = 0: give a damping rho > 0")
        i00, i01, i11 = a11 / det, -a01 / det, a00 / det   # the symmetric inverse
        return np.array([[j00 * i00 + j10 * i01, j00 * i01 + j10 * i11],
                         [j01 * i00 + j11 * i01, j01 * i01 + j11 * i11]])
    try:
        return J.T @ np.linalg.inv(J @ J.T + (rho * rho) * np.eye(m))
    except np.linalg.LinAlgError:
        raise InvalidInputError("Jacobian is singular and rho = 0: give a damping rho > 0") from None
