"""Adaptive servo on linear plants: convergence, latency pairing, dead band, limits, safety."""
import math

import numpy as np
import pytest

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.control.servo import AdaptiveServo, Measurement, ServoConfig, _History

# Unscaled forward Jacobian of a rig-like module: px/s and 1/px/s per mm/s.
J_TRUE = np.array([[0.47, 0.93], [-1.6e-5, 1.6e-5]])
L = 250.0


def run_linear(J0, f0, f_goal, latency_s=0.0, dead_band=0.0, steps=400, dt=0.1, cfg=None,
               lengths=(120.0, 120.0), noise=0.0, seed=0):
    """Integrate f' = J_true v_eff at 1 ms; frames every 33 ms delivered after `latency_s`."""
    rng = np.random.default_rng(seed)
    servo = AdaptiveServo(cfg or ServoConfig(require_tendon_state=False))
    servo.activate(J0, L, 0.0)
    f = np.array(f0, dtype=float)
    frames = []  # (stamp, f)
    t, v = 0.0, np.zeros(2)
    next_frame = 0.0
    trace = []
    for _ in range(steps):
        avail = [fr for fr in frames if fr[0] + latency_s <= t + 1e-12]
        m = Measurement(avail[-1][0], tuple(avail[-1][1])) if avail else None
        out = servo.step(t, m, f_goal, np.zeros(2), np.array(lengths), dt)
        v = out.v
        trace.append((t, f.copy(), out))
        for _ in range(int(round(dt / 0.001))):
            v_eff = np.sign(v) * np.maximum(np.abs(v) - dead_band, 0.0)
            f = f + J_TRUE @ v_eff * 0.001
            t += 0.001
            if t >= next_frame - 1e-12:
                frames.append((t, f + rng.normal(0, 1, 2) * noise * np.array([1.0, 1 / L])))
                next_frame += 1 / 30
    return servo, f, trace


def scaled_error(f, goal):
    return abs(f[0] - goal[0]) / goal[0], abs(f[1] - goal[1]) * goal[0]


@pytest.mark.parametrize("gain_error", [0.5, -0.5])
def test_converges_with_50_percent_wrong_initial_jacobian(gain_error):
    goal = np.array([250.0, 0.003])
    servo, f, _ = run_linear((1 + gain_error) * J_TRUE, (150.0, 0.0), goal)
    es, eth = scaled_error(f, goal)
    assert es < 1e-3 and eth < 2e-3


@pytest.mark.parametrize("latency_s", [0.06, 0.1, 0.14])
def test_jacobian_learned_under_latency_predicts_the_commanded_motion(latency_s):
    # Broyden learns J along the directions it is excited in; there the learned J must predict the
    # true feature rate, however late the frames arrive (frames paired with the commands by stamp).
    goal = np.array([260.0, 0.004])
    servo, f, trace = run_linear(1.5 * J_TRUE, (120.0, 0.0), goal, latency_s=latency_s)
    es, eth = scaled_error(f, goal)
    assert es < 2e-3 and eth < 3e-3
    S = np.array([1 / L, L])[:, None]
    vs = np.array([o.v for _, _, o in trace if np.linalg.norm(o.v) > 0.5]).T
    rel = np.linalg.norm(S * (servo.jacobian - J_TRUE) @ vs, axis=0) / np.linalg.norm(S * J_TRUE @ vs, axis=0)
    assert vs.shape[1] > 100
    assert np.median(rel) < 0.05 and np.max(rel) < 0.1
    # ...whereas the initial guess was 50 % off along every direction.
    assert np.all(np.linalg.norm(S * (1.5 * J_TRUE - J_TRUE) @ vs, axis=0)
                  / np.linalg.norm(S * J_TRUE @ vs, axis=0) > 0.49)


def test_history_pairs_commands_by_time():
    h = _History()
    h.push(0.0, np.array([1.0, 0.0]))
    h.push(0.1, np.array([3.0, 1.0]))
    h.push(0.2, np.array([0.0, 0.0]))
    # Frames at 0.05 and 0.15 saw half of each command: mean v = [2, 0.5].
    assert h.integral(0.05, 0.15) / 0.1 == pytest.approx([2.0, 0.5])
    assert h.integral(0.3, 0.2) == pytest.approx([0.0, 0.0])


def test_dead_band_leaves_no_steady_error():
    goal = np.array([250.0, 0.003])
    _, f_pi, _ = run_linear(J_TRUE, (150.0, 0.0), goal, dead_band=0.2, steps=600)
    _, f_p, _ = run_linear(J_TRUE, (150.0, 0.0), goal, dead_band=0.2, steps=600,
                           cfg=ServoConfig(require_tendon_state=False, integral_gain=0.0))
    es_pi, eth_pi = scaled_error(f_pi, goal)
    es_p, eth_p = scaled_error(f_p, goal)
    assert es_pi < 2e-4 and eth_pi < 1e-3
    # Without the integral the same loop keeps a visible error: the test can tell the difference.
    assert max(es_p / 2e-4, eth_p / 1e-3) > 1.0


def test_speed_saturation_keeps_direction():
    cfg = ServoConfig(require_tendon_state=False, v_max_mm_s=2.0)
    _, _, trace = run_linear(J_TRUE, (100.0, 0.0), (300.0, 0.0), steps=5, cfg=cfg)
    out = trace[-1][2]
    assert np.max(np.abs(out.v)) == pytest.approx(2.0)
    assert out.saturated.any()


def test_never_commands_past_a_tendon_limit():
    cfg = ServoConfig(require_tendon_state=True)
    servo = AdaptiveServo(cfg)
    servo.activate(J_TRUE, L, 0.0)
    # At the lower limit and asked to shrink: that channel may not go further down.
    out = servo.step(0.1, Measurement(0.05, (200.0, 0.0)), (100.0, 0.0), (0, 0), (80.0, 80.2), 0.1)
    lo = cfg.tendon_min_mm + cfg.limit_margin_mm
    assert np.all(np.array([80.0, 80.2]) + out.v * 0.1 >= np.minimum(lo, [80.0, 80.2]) - 1e-12)
    assert out.saturated.all()
    out = servo.step(0.2, Measurement(0.15, (100.0, 0.0)), (400.0, 0.0), (0, 0), (199.8, 150.0), 0.1)
    # Already inside the margin at the top: it may only come back down.
    assert out.v[0] <= 0.0 and out.saturated[0]


def test_stops_on_stale_invalid_or_missing_data():
    servo = AdaptiveServo(ServoConfig())
    servo.activate(J_TRUE, L, 0.0)
    m = Measurement(0.0, (200.0, 0.0))
    assert servo.step(0.1, m, (250.0, 0.0), (0, 0), None).status == "no_tendon_state"
    out = servo.step(0.2, m, (250.0, 0.0), (0, 0), (100.0, 100.0))
    assert out.status == "ok" and np.any(out.v != 0)
    out = servo.step(0.9, None, (250.0, 0.0), (0, 0), (100.0, 100.0))
    assert out.status == "stale" and np.all(out.v == 0)
    out = servo.step(1.0, Measurement(0.95, (math.nan, 0.0)), (250.0, 0.0), (0, 0), (100.0, 100.0))
    assert out.status == "invalid" and np.all(out.v == 0) and np.all(np.isfinite(out.error))


def test_reset_restores_initial_guess_and_is_counted():
    servo, _, _ = run_linear(1.5 * J_TRUE, (150.0, 0.0), (250.0, 0.003), steps=100)
    assert not np.allclose(servo.jacobian, 1.5 * J_TRUE)
    n = servo.reset_count
    servo.activate(1.5 * J_TRUE, L, 10.0)
    assert servo.reset_count == n + 1
    assert servo.jacobian == pytest.approx(1.5 * J_TRUE)


def test_deterministic():
    a = run_linear(1.5 * J_TRUE, (150.0, 0.0), (250.0, 0.003), latency_s=0.1, noise=0.5, steps=100)
    b = run_linear(1.5 * J_TRUE, (150.0, 0.0), (250.0, 0.003), latency_s=0.1, noise=0.5, steps=100)
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[0].jacobian, b[0].jacobian)


def test_bad_config_and_activation():
    with pytest.raises(ConfigurationError):
        ServoConfig(eta=2.0)
    with pytest.raises(ConfigurationError):
        ServoConfig(gain=float("nan"))
    servo = AdaptiveServo()
    with pytest.raises(InvalidInputError):
        servo.activate(np.zeros((2, 2)), L, 0.0)
    with pytest.raises(InvalidInputError):
        servo.activate(J_TRUE, -1.0, 0.0)
    assert servo.step(0.0, None, (1, 0), (0, 0), (100, 100)).status == "inactive"


def test_a_noisy_frame_alone_never_updates_the_jacobian():
    """A slow motion (expected change per frame well inside the noise) and one wild frame: the
    outlier must not trigger an update — the gate is the change the command is expected to make,
    not the measured one — and the Jacobian stays near the truth."""
    servo = AdaptiveServo(ServoConfig(require_tendon_state=False, noise_warmup_frames=0, gain=0.2))
    servo.activate(J_TRUE, L, 0.0)
    f = np.array([100.0, 0.002])
    goal = f + np.array([10.0, 0.0])                                  # ~1 mm/s of command
    t, flags = 0.0, []
    for k in range(40):
        jump = np.array([8.0, 0.003]) if k == 25 else np.zeros(2)    # one wild frame
        out = servo.step(t, Measurement(t, tuple(f + jump)), goal, np.zeros(2), None, 1 / 30)
        assert np.linalg.norm(out.v) > ServoConfig().min_update_speed_mm_s
        flags.append(out.updated)
        f = f + J_TRUE @ out.v / 30
        t += 1 / 30
    assert not flags[25]
    assert np.allclose(servo.jacobian, J_TRUE, rtol=0.2, atol=0)


def test_no_update_before_the_noise_estimate_has_warmed_up():
    cfg = ServoConfig(require_tendon_state=False, noise_warmup_frames=20)
    servo, _, trace = run_linear(1.5 * J_TRUE, [80.0, 0.0], [120.0, 0.004], steps=60, cfg=cfg, noise=0.5)
    first = next(t for t, _, out in trace if out.updated)
    assert first >= 20 / 30, first        # frames every 33 ms: 20 noise samples need > 0.66 s
    assert any(out.updated for _, _, out in trace)


def test_the_kappa_gain_is_the_plain_gain_at_every_length():
    """A short module is not held back: the same bending error gives the same command at half of
    s* as at s* (issue 12: a length-scaled gain grew the body straight and bent it late)."""
    def v(frac, e):
        servo = AdaptiveServo(ServoConfig(require_tendon_state=False))
        servo.activate(J_TRUE, L, 0.0)
        ref = np.array([frac * L, 0.002])
        return servo.step(0.0, Measurement(0.0, tuple(ref + e)), ref, np.zeros(2), None, 0.1).v
    kappa_error = np.array([0.0, -1e-4])   # unsaturated
    assert np.max(np.abs(v(1.0, kappa_error))) > 0.1
    assert np.allclose(v(0.3, kappa_error), v(1.0, kappa_error), rtol=1e-12, atol=0)
