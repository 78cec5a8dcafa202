"""What the user sees of a run, from the simulator's ground truth (issue 12, item 1).

:mod:`.metrics` compares features with features; a run can match its own features and still leave
the tip beside the goal. These metrics compare the *true* arm, imaged through the *true* camera,
with what the user asked for. They are rebuilt from the run record's true tendon lengths
(``RunRecord.tendon_mm``) and the rig (``SimConfig``: true tendon offsets, base pose, camera), so
nothing the controller estimated enters them. Image px, angles in degrees unless a name says rad.

* **Tip error** — at the end of the run: the true end-effector backbone point (the last module's
  tip) imaged by the true camera, against the committed goal ``RunRecord.goal``: position distance
  (px) and the absolute difference of headings (deg), the tip heading being the direction of the
  imaged backbone tangent (the same convention as the goal, ``atan2(dv, du)``).
* **Body deviation** — while the arm grows (from module 1's activation until the last switch rule
  fires, or the end of the run): per control cycle, the largest distance (px) from the grown true
  body (modules ``1..i``, ``i`` the active module; later modules are still shrunk and carried) to
  the *followable curve*; the run's value is the largest over those cycles.

  The followable curve is the curve the body can physically follow from the shrunk state: the
  desired curve the IK planned (``RunRecord.desired``, image arcs) with the active module ``i``'s
  arc replaced by the part the module can already be. That arc starts at the desired base of
  module ``i``; its length is the true module's current image arc length ``ŝ`` (capped at the
  desired ``s*``: a module grown beyond its target is off the curve by the excess); its central
  angle is the desired one at that length, ``κ* min(ŝ, s*)``, clipped to the bending range the
  true tendons allow at the module's true arc length (:meth:`TendonGeometry.theta_range` with
  the true offset: a shrunk module is necessarily straight, and a short one bends only as far as
  its tendon limits let it). Earlier modules keep their desired arcs. So a body that bends as soon
  as, and as far as, it physically can while following the desired curve scores 0; growing
  straight and bending late scores the distance that costs. The image arc's central angle is
  taken equal to the true one (exact for an untilted camera, first order under tilt).
* **Final body deviation** — at the end of the run: the largest distance (px) from the whole true
  body to the desired curve. After growth the tip alignment moves every module a little to put
  the end effector on the goal; this is what that costs the shape.
* **Contacts** — whole-body, from ``RunRecord.clearance_px`` (every module's true backbone,
  shrunk modules carried at the tip included): a cycle is in contact when the backbone comes
  closer than the body radius to an obstacle; reported as the number of contact episodes.
* **Bending overshoot** of module ``i`` (% of ``θ* = κ* s*``): from its activation to the end of
  growth (as for the body deviation), ``100 max(0, max_t sign(θ*) (θ(t) - θ*)) / |θ*|`` with
  ``θ(t)`` the true image central angle (the arc fitted to the true base pose and tip, both imaged). Not judged
  (``None``) when ``|θ*|`` is below ``theta_floor_rad``: a per cent of almost nothing says
  nothing; the absolute excess (rad) is reported beside it for every module.
* **Converged** — the tip is within ``tip_tol_px`` and ``heading_tol_deg`` of the goal AND the
  run reached its final state (``RunRecord.done_time``: growth done and the tip aligned, no
  failure). Matching features alone is not
  convergence.
* **IK refused** — the run's goal was refused by the controller's IK before anything moved
  (``RunRecord.failure`` starts with ``"unreachable goal"``); such a run is not converged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from origami_arm_vs.control.tip_align import tip_error
from origami_arm_vs.evaluation.metrics import BODY_RADIUS_PX, collision_metrics, compute_metrics
from origami_arm_vs.model.arc import Arc, distance_to_chain, fit_arc
from origami_arm_vs.model.sweep import followable_arc
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.sim.loop import RunRecord
from origami_arm_vs.sim.pinhole import PinholeCamera
from origami_arm_vs.sim.rig_family import image_pose, true_chain_mm
from origami_arm_vs.sim.simulator import SimConfig

#: Prefix of ``RunRecord.failure`` when the IK refused the goal (sim/loop.py).
IK_REFUSED_PREFIX = "unreachable goal"


@dataclass(frozen=True)
class UserMetricConfig:
    tip_tol_px: float = 3.0           #: converged: tip position within this of the goal (px)
    heading_tol_deg: float = 1.0      #: converged: tip heading within this of the goal (deg)
    theta_floor_rad: float = 0.1      #: |θ*| below this: bending overshoot % not judged
    body_radius_px: float = BODY_RADIUS_PX
    points_per_module: int = 64       #: true backbone samples per module for the body deviation


def body_deviation_px(grown_body_px: np.ndarray, desired: Sequence[Arc], active: int, s_px: float,
                      theta_range_rad: tuple[float, float]) -> float:
    """Largest distance (px) of the grown body points (k, 2) to the followable curve of ``active``."""
    curve = tuple(desired[:active]) + (followable_arc(desired[active], s_px, theta_range_rad),)
    return float(np.max(distance_to_chain(grown_body_px, curve)))


def bending_overshoot(theta_rad: np.ndarray, theta_star: float, floor_rad: float) -> tuple[Optional[float], float]:
    """(overshoot % of |θ*| or ``None`` below the floor, excess rad ≥ 0) of a central-angle history."""
    th = np.asarray(theta_rad, dtype=float)
    th = th[np.isfinite(th)]
    if th.size == 0:
        return None, float("nan")
    sign = 1.0 if theta_star >= 0 else -1.0
    excess = max(0.0, float(np.max(sign * (th - theta_star))))
    if abs(theta_star) < floor_rad:
        return None, excess
    return 100.0 * excess / abs(theta_star), excess


class _Truth:
    """The true arm of a rig for given tendon lengths, in world mm and image px."""

    def __init__(self, sim: SimConfig):
        self.sim = sim
        self.camera = PinholeCamera(sim.intrinsics, sim.camera_pose)
        g = sim.geometry
        self.geoms = [TendonGeometry(float(d), g.length_min_mm, g.length_max_mm) for d in sim.true_offsets_mm]

    def image_arc(self, arc_mm: Arc) -> Arc:
        """The arc fitted to the imaged base pose and tip (the image-space truth features)."""
        return fit_arc(image_pose(self.camera, arc_mm.base), self.camera.project(arc_mm.point(arc_mm.s)[None, :])[0])


def user_metrics(record: RunRecord, sim: SimConfig, cfg: UserMetricConfig | None = None) -> dict:
    """The user-facing metrics of one run as a JSON-ready dict (``None`` where undefined)."""
    cfg = cfg or UserMetricConfig()
    failure = record.failure
    out: dict = {"converged": False, "failure": failure,
                 "ik_refused": bool(failure is not None and failure.startswith(IK_REFUSED_PREFIX)),
                 "done": record.done_time is not None, "ee_err_px": None, "heading_err_deg": None,
                 "body_dev_px": None, "final_body_dev_px": None, "bend_overshoot_pct": None, "modules": [],
                 "contacts": None}
    if record.t is None or len(record.t) == 0 or not record.desired:
        return out
    truth = _Truth(sim)
    n = sim.n_modules
    t = np.asarray(record.t, dtype=float)
    arcs_t = [true_chain_mm(sim, L) for L in record.tendon_mm]
    ee_err, head_err = tip_error(record.goal, image_pose(truth.camera, arcs_t[-1][-1].tip()))
    out["ee_err_px"], out["heading_err_deg"] = ee_err, head_err

    # Body deviation while growing.
    start = record.switch_times[0] if record.switch_times else t[0]
    end = next((x for x in (record.growth_time, record.done_time) if x is not None), t[-1])
    window = (t >= start - 1e-9) & (t <= end + 1e-9)
    dev = np.full(len(t), np.nan)
    for k in np.flatnonzero(window):
        i = int(record.active[k])
        arcs = arcs_t[k]
        body = np.vstack([truth.camera.project(arcs[m].points(cfg.points_per_module)) for m in range(i + 1)])
        s_px = truth.image_arc(arcs[i]).s
        dev[k] = body_deviation_px(body, record.desired, i, s_px, truth.geoms[i].theta_range(arcs[i].s))
    out["body_dev_px"] = float(np.nanmax(dev)) if np.any(np.isfinite(dev)) else None
    # The final body against the desired curve: what the tip alignment cost the shape.
    final = np.vstack([truth.camera.project(a.points(cfg.points_per_module)) for a in arcs_t[-1]])
    out["final_body_dev_px"] = float(np.max(distance_to_chain(final, record.desired)))

    # Bending overshoot per module.
    worst_pct = None
    for i in range(n):
        s_star, k_star = (float(x) for x in record.targets[i])
        theta_star = k_star * s_star
        m: dict = {"module": i + 1, "theta_star_rad": theta_star, "activated": i < len(record.switch_times)}
        if m["activated"]:
            after = np.flatnonzero((t >= record.switch_times[i] - 1e-9) & (t <= end + 1e-9))
            theta = np.array([truth.image_arc(arcs_t[k][i]).theta for k in after])
            pct, excess = bending_overshoot(theta, theta_star, cfg.theta_floor_rad)
            m["bend_overshoot_pct"], m["bend_excess_rad"] = pct, excess
            in_mod = window & (np.asarray(record.active) == i)
            m["body_dev_px"] = float(np.nanmax(dev[in_mod])) if np.any(np.isfinite(dev[in_mod])) else None
            if pct is not None:
                worst_pct = pct if worst_pct is None else max(worst_pct, pct)
        out["modules"].append(m)
    out["bend_overshoot_pct"] = worst_pct

    col = collision_metrics(record, cfg.body_radius_px)
    out["contacts"] = col["episodes"] if col["judged"] else None
    out["min_clearance_px"] = col["min_clearance_px"]
    out["converged"] = bool(record.done_time is not None and failure is None
                            and ee_err <= cfg.tip_tol_px and head_err <= cfg.heading_tol_deg)
    return out


def judge(record: RunRecord, sim: SimConfig, cfg: UserMetricConfig | None = None) -> dict:
    """One run as scenarios and the bench report it: the feature metrics (:func:`compute_metrics`,
    whose verdict stays under ``features_converged``), the user metrics under ``"user"``, and
    ``"converged"`` = the user's verdict (tip on the goal, growth done)."""
    m = compute_metrics(record)
    m["user"] = user_metrics(record, sim, cfg)
    m["converged"] = m["user"]["converged"]
    return m


#: Keys of :func:`user_metrics` summarised by :func:`summarize_user` (median and worst = largest).
USER_SUMMARY_KEYS = ("ee_err_px", "heading_err_deg", "body_dev_px", "final_body_dev_px", "bend_overshoot_pct")


def summarize_user(results: list[dict]) -> dict:
    """Over runs: goals, converged, ik_refused, and median/worst of each of ``USER_SUMMARY_KEYS``
    (runs where a value is undefined are left out and counted under ``"undefined"``)."""
    out: dict = {"goals": len(results), "converged": sum(bool(r.get("converged")) for r in results),
                 "ik_refused": sum(bool(r.get("ik_refused")) for r in results)}
    for key in USER_SUMMARY_KEYS:
        vals = np.array([r[key] for r in results if r.get(key) is not None], dtype=float)
        out[key] = {"median": float(np.median(vals)) if vals.size else None,
                    "worst": float(np.max(vals)) if vals.size else None,
                    "undefined": int(len(results) - vals.size)}
    judged = [r["contacts"] for r in results if r.get("contacts") is not None]
    out["corridor_runs"], out["corridor_contacts"] = len(judged), int(sum(c > 0 for c in judged))
    return out
