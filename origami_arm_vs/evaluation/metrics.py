"""Run metrics, defined once here (README "Metrics" repeats these definitions).

All errors are of the *ground-truth* image features of each module — the arc fitted to the
projected true base pose and true tip — against the module's final target ``(s*, kappa*)``, so a
biased estimator cannot hide behind its own measurement. The same numbers for the measured
features the servo saw are reported beside them where they exist.

The features are the controller's targets until growth is done (``RunRecord.growth_time``, the
last switch rule); after it the tip alignment moves every module a little to put the end effector
on the goal (doc/design.md §3), so every feature metric below ends there ("the end of growth";
the end of the run when the record has no growth time). The user-facing verdict is
:mod:`.user_metrics`.

* **Steady-state error** of module ``i``: mean over the last ``steady_window_s`` before the end of
  growth, while the reference stands still, of ``e_s / s*`` (reported in %) and of
  ``|e_kappa| s*`` (rad: a bending-angle error, meaningful when ``kappa* ~ 0``). Module 1 is judged
  at the end of growth too: it must have stayed put while module 2 grew.
* **Overshoot** of a feature of module ``i``: ``max(0, max_t sign(step) (f(t) - f*)) / |step|`` in %,
  over the time from the module's activation to the end of growth, with ``step = f* - f(start)``.
  A feature whose step is below ``step_noise_factor`` (5) times its measurement noise is skipped
  and reported as ``null``: its "overshoot" would be noise divided by almost nothing. The noise is
  the servo's own running estimate for that module (median over the module's cycles; scaled
  units: ``σ_s / s*`` and ``σ_kappa s*``), and never less than the floors ``noise_s_px`` and
  ``noise_theta_rad``. The noise-driven wander of a short module's curvature is ~0.03 rad of
  bending, so kappa steps below ~0.15 rad are not judged.
* **Settling time** of module ``i`` (s): from the moment its growing reference reached ``s*``
  until both true errors stay inside the acceptance band (``|e_s| <= band_s s*`` and
  ``|e_kappa| s* <= band_theta_rad``) until the end of growth; ``null`` if they never do.
* **Whole-body deviation while growing** (px and % of the desired total length ``sum s*``): the
  largest distance from the grown part of the true body (modules ``1..i``; later modules are still
  shrunk and not meant to lie on the curve) to the desired shape, over the growth phase of module
  ``i`` — from the first cycle at which the active module's true curvature matches its reference
  (``|kappa - kappa*| s* <= band_theta_rad``; a shrunk module cannot bend, so before that the body is
  *necessarily* off the curve) until the module switch. Max and mean over those cycles.
  ``deviation_phase_max_pct`` is the same maximum over the whole phase, from the activation on:
  a controller that leaves the curvature for later (direct shape servoing) is judged on its path
  too, not only once it has bent.
* **Converged**: every module's switch rule fired within the time limit, and every module's
  steady-state error is inside the band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from origami_arm_vs.sim.loop import RunRecord


@dataclass(frozen=True)
class MetricConfig:
    steady_window_s: float = 2.0
    band_s: float = 0.01            #: acceptance band of |e_s| / s*
    band_theta_rad: float = 0.02    #: acceptance band of |e_kappa| s*
    noise_s_px: float = 1.0
    noise_theta_rad: float = 0.01
    step_noise_factor: float = 5.0


def _finite_or_none(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def module_phase(record: RunRecord, i: int) -> tuple[float, float]:
    """(start, end) time of module ``i``'s growth phase: its activation to the next switch (or end)."""
    start = record.switch_times[i]
    end = record.switch_times[i + 1] if i + 1 < len(record.switch_times) else float(record.t[-1])
    return start, end


def compute_metrics(record: RunRecord, cfg: MetricConfig | None = None) -> dict:
    """All metrics of one run as a JSON-ready dict (numbers, ``None`` where undefined)."""
    cfg = cfg or MetricConfig()
    out: dict = {"features_converged": False, "failure": record.failure, "modules": []}
    if record.t is None or len(record.t) == 0:
        return out
    t = record.t
    n_mod = record.targets.shape[0]
    total_len = float(np.sum(record.targets[:, 0]))
    # Features are the controller's targets until growth is done; after it the tip alignment
    # trades them for the end-effector pose (doc/design.md §3), so they are judged at that moment.
    # Steady = the reference no longer moves (the switch rule's own window), up to that moment.
    t_end = record.growth_time if getattr(record, "growth_time", None) is not None else t[-1]
    steady = (t >= t_end - cfg.steady_window_s) & (t <= t_end + 1e-9) & ~np.asarray(record.growing, dtype=bool)
    if not np.any(steady):
        steady = (t >= t_end - cfg.steady_window_s) & (t <= t_end + 1e-9)
    all_in_band = True
    for i in range(n_mod):
        s_star, k_star = record.targets[i]
        m: dict = {"module": i + 1, "s_star_px": float(s_star), "kappa_star_per_px": float(k_star)}
        if i >= len(record.switch_times):
            m["reached"] = False
            all_in_band = False
            out["modules"].append(m)
            continue
        m["reached"] = True
        true_f = record.true_features[:, i, :]
        e_s = (true_f[:, 0] - s_star) / s_star
        e_th = (true_f[:, 1] - k_star) * s_star
        ss_s = float(np.mean(e_s[steady]))
        ss_th = float(np.mean(np.abs(e_th[steady])))
        m["steady_state_error_s_pct"] = 100.0 * ss_s
        m["steady_state_error_theta_rad"] = ss_th
        meas = record.f_meas[:, :]
        sel = steady & (record.active == i) & np.isfinite(meas[:, 0])
        if np.any(sel):
            m["measured_steady_state_error_s_pct"] = float(100.0 * np.mean((meas[sel, 0] - s_star) / s_star))
            m["measured_steady_state_error_theta_rad"] = float(np.mean(np.abs((meas[sel, 1] - k_star) * s_star)))
        in_band = abs(ss_s) <= cfg.band_s and ss_th <= cfg.band_theta_rad
        all_in_band &= in_band
        m["in_band"] = bool(in_band)

        start, end = module_phase(record, i)
        after = (t >= start) & (t <= t_end + 1e-9)   # the growth transient, not the tip alignment
        f0 = true_f[np.argmax(after)]
        over = {}
        act = record.active == i
        sigma = np.median(record.noise[act], axis=0) if record.noise is not None and np.any(act) else np.zeros(2)
        noise_s = max(cfg.noise_s_px, float(sigma[0]) * s_star)
        noise_k = max(cfg.noise_theta_rad, float(sigma[1])) / s_star
        m["noise_s_px"], m["noise_theta_rad"] = noise_s, noise_k * s_star
        for k, name, noise in ((0, "s", noise_s), (1, "kappa", noise_k)):
            step = (s_star if k == 0 else k_star) - f0[k]
            if abs(step) < cfg.step_noise_factor * noise:
                over[name] = None
                continue
            excess = np.sign(step) * (true_f[after, k] - (s_star if k == 0 else k_star))
            over[name] = float(100.0 * max(0.0, float(np.max(excess))) / abs(step))
        m["overshoot_s_pct"] = over["s"]
        m["overshoot_kappa_pct"] = over["kappa"]

        # Settling: from the end of growth of the reference.
        grow_end_idx = np.where(after & (record.active == i) & ~record.growing)[0]
        if len(grow_end_idx):
            t_ref_final = t[grow_end_idx[0]]
            inside = (np.abs(e_s) <= cfg.band_s) & (np.abs(e_th) <= cfg.band_theta_rad)
            judged = (t >= t_ref_final) & (t <= t_end + 1e-9)
            outside_after = np.where(judged & ~inside)[0]
            if len(outside_after) == 0:
                m["settling_time_s"] = 0.0
            elif outside_after[-1] == np.flatnonzero(judged)[-1]:
                m["settling_time_s"] = None
            else:
                m["settling_time_s"] = float(t[outside_after[-1] + 1] - t_ref_final)
        else:
            m["settling_time_s"] = None

        # Deviation while growing, after the curvature first matched.
        phase = (t >= start) & (t < end) if end > start else (t >= start)
        matched = phase & (np.abs(e_th) <= cfg.band_theta_rad)
        if np.any(matched):
            w = phase & (t >= t[np.argmax(matched)])
        else:
            w = phase
        dev = record.deviation_px[w] if np.any(w) else np.array([np.nan])
        m["deviation_max_px"] = _finite_or_none(np.max(dev))
        m["deviation_mean_px"] = _finite_or_none(np.mean(dev))
        m["deviation_max_pct"] = _finite_or_none(100.0 * np.max(dev) / total_len)
        m["deviation_mean_pct"] = _finite_or_none(100.0 * np.mean(dev) / total_len)
        dev_phase = record.deviation_px[phase] if np.any(phase) else np.array([np.nan])
        m["deviation_phase_max_pct"] = _finite_or_none(100.0 * np.max(dev_phase) / total_len)
        m["curvature_matched_at_s"] = _finite_or_none(t[np.argmax(matched)] - start) if np.any(matched) else None
        out["modules"].append(m)

    devs = [m.get("deviation_max_pct") for m in out["modules"] if m.get("deviation_max_pct") is not None]
    out["deviation_max_pct"] = max(devs) if devs else None
    out["total_length_px"] = total_len
    out["done_time_s"] = _finite_or_none(record.done_time)
    out["sim_time_s"] = float(t[-1])
    out["wall_time_s"] = float(record.wall_time_s)
    # In features only: not what a user calls converged (user_metrics.judge adds that verdict).
    out["features_converged"] = bool(record.done_time is not None and all_in_band and record.failure is None)
    return out


#: Per-module metrics summarised over runs, and whether "worst" means largest magnitude.
SUMMARY_KEYS = ("steady_state_error_s_pct", "steady_state_error_theta_rad", "overshoot_s_pct",
                "overshoot_kappa_pct", "settling_time_s", "deviation_max_pct", "deviation_mean_pct",
                "deviation_max_px", "deviation_phase_max_pct")


def summarize(results: list[dict]) -> dict:
    """Median and worst (largest magnitude) of each per-module metric over many runs.

    Undefined values (``None``: skipped overshoots, never-settled modules) are left out of the
    statistics and counted under ``"undefined"``, so a reader can see what was not judged.
    """
    out: dict = {"goals": len(results), "converged": sum(bool(r.get("converged")) for r in results),
                 "features_converged": sum(bool(r.get("features_converged")) for r in results)}
    for key in SUMMARY_KEYS:
        vals = [mm.get(key) for r in results for mm in r.get("modules", []) if mm.get("reached")]
        defined = np.abs(np.array([v for v in vals if v is not None], dtype=float))
        out[key] = {
            "median": float(np.median(defined)) if defined.size else None,
            "worst": float(np.max(defined)) if defined.size else None,
            "count": int(defined.size),
            "undefined": int(sum(v is None for v in vals)),
        }
    return out


#: Half the width the body is drawn with (``render.RenderConfig.body_width_px`` = 10 px): a backbone
#: point closer than this to an obstacle means the body touches it.
BODY_RADIUS_PX = 5.0


def collision_metrics(record: RunRecord, body_radius_px: float = BODY_RADIUS_PX) -> dict:
    """Whole-body collisions of one run, from the ground truth (``record.clearance_px``: the least
    signed distance of every module's true backbone to any obstacle, per control cycle).

    A cycle is *in contact* when that distance is below ``body_radius_px``. Reported: whether the
    run touched an obstacle at all, the number of contact episodes (runs of consecutive contact
    cycles), the time in contact (s) and the least clearance (px, negative = the backbone inside an
    obstacle). ``judged`` is false for a run without obstacles or without cycles. The same for the
    grown part only (modules 1..active, ``record.clearance_grown_px``) under ``"grown"``: a module
    still shrunk is carried along straight and is no controller's doing.
    """
    out = _contacts(record.t, record.clearance_px, body_radius_px)
    out["grown"] = _contacts(record.t, record.clearance_grown_px, body_radius_px)
    return out


def _contacts(t, c, body_radius_px: float) -> dict:
    if c is None or len(c) == 0 or not np.any(np.isfinite(c)):
        return {"judged": False, "collided": None, "episodes": None, "contact_time_s": None,
                "min_clearance_px": None}
    c = np.where(np.isfinite(c), c, np.inf)
    hit = c < float(body_radius_px)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    episodes = int(hit[0]) + int(np.sum(hit[1:] & ~hit[:-1]))
    return {"judged": True, "collided": bool(hit.any()), "episodes": episodes,
            "contact_time_s": float(hit.sum() * dt), "min_clearance_px": float(np.min(c)),
            "body_radius_px": float(body_radius_px)}
