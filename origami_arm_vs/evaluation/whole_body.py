"""Baseline (b) of issue 12: the whole-body direct shape servo of the authors' prior work.

Every module is servoed to its final features ``(s*, kappa*)`` at once, from the first frame:
no growing reference, no module sequencing, no switch between modules. Each module ``i`` has
its own adaptive servo (:class:`~origami_arm_vs.control.servo.AdaptiveServo`, eq. 4 with the
Broyden update, eqs. 5-6) on its own two tendon channels, started from the same nominal guess
as ours (:class:`~origami_arm_vs.control.grow.JacobianRestart` at the module's start length and
target curvature, at the per-module image scale of the IK). The reference stands at the target
with no feed-forward, so the servo's curvature gain is the plain eq. 4 gain from the start
(``min(1, s_ref / s*)^4 = 1``). The calibration at rest (base pose, image scale), the IK
(:func:`~origami_arm_vs.model.planner.plan_shape`, obstacles included), the tendon limits and the
final tip alignment (:class:`~origami_arm_vs.control.tip_align.TipStage`) are ours, so the
comparison isolates the growth approach.

**What the baseline is handed that ours is not (this favours the baseline).** Module ``i``'s
features need module ``i``'s base pose and tip while the later modules move. The static tip
offset of the shape estimator (a point fixed to the end-effector marker) is right only while
every later module is shrunk, which is never the case here, and the prior work had no other
measurement of an inner module boundary. So the internal boundaries come from the simulator's
ground truth (:meth:`ArmSimulator.ground_truth`: ``module_bases_pose_px`` and
``module_tips_px``, noise-free): module 1's base is the measured base-marker pose, as for ours;
the last module's tip is the measured end-effector pose, as for ours; every boundary in between
is the true one. With ``truth_latency`` (the default) each frame's boundaries are the truth at
that frame's capture instant, delivered with the frame (the same latency as the markers);
without it they are the truth of the control instant (no latency at all). No marker noise
enters them, and no module tip is estimated, so an error of ours' shape estimate at a switch
(issue 12: the tip heading under perspective) cannot happen to this baseline.

**Growth done** is the analogue of ours' last switch rule: every module's windowed mean error
(``ReferenceConfig.window`` fresh frames) is within ``tol_s`` and ``tol_theta_rad`` at the same
time. Then the tip alignment runs exactly as ours (with the modules' learned Jacobians).
**No re-plan**: a module held at a tendon limit while the arm no longer moves
(``LoopConfig.stall_time_s`` with every tendon within ``STALL_MOTION_MM`` of where it was) ends
the run with a failure; ours re-plans in that case, the prior work did not.

**Speed factor** ``f`` (the bench's ×1, ×1.5, ×2): the baseline has no growth speed; its motion
is set by the servo gain and the velocity cap, since with the whole error present from the start
it runs at the cap for most of the way. ``f`` multiplies both: ``lambda = f * ServoConfig.gain``
and ``v_max = f * ServoConfig.v_max_mm_s`` (1/s and 8 mm/s per channel at ×1, the settings ours
runs with; 12 and 16 mm/s at ×1.5 and ×2). The simulated actuators saturate at
``SimConfig.actuator_vmax_mm_s`` (12 mm/s in the family), so at ×2 the cap is reached only as far
as the actuators allow (per channel, which also bends the command's direction).

The run returns the :class:`~origami_arm_vs.sim.loop.RunRecord` of the one-process loop, so
:mod:`origami_arm_vs.evaluation.user_metrics` judges it unchanged. Record conventions here: every
module is activated at the same time (``switch_times`` holds the start time ``n`` times) and the
``active`` index is the last module in every cycle, so the *grown body* of the body deviation is
the whole arm from the first cycle, against the desired curve of modules ``1..n-1`` and the
followable part of module ``n``'s; ``f_meas``, ``f_ref``, ``error``, ``jacobian`` and ``noise``
are the last module's; ``growing`` is always False (the reference never moves).

Units: image px, rad, mm, mm/s, s.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from origami_arm_vs.control.grow import JacobianRestart
from origami_arm_vs.control.servo import AdaptiveServo, Measurement, ServoConfig
from origami_arm_vs.control.tip_align import TipStage, pose_mean, tip_error
from origami_arm_vs.errors import ConfigurationError, OrigamiArmError, UnreachableGoalError
from origami_arm_vs.evaluation.user_metrics import body_deviation_px
from origami_arm_vs.model.sweep import followable_arc
from origami_arm_vs.model.arc import Arc, Pose, distance_to_chain, fit_arc
from origami_arm_vs.model.planner import plan_shape
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.sim.loop import LoopConfig, LoopRow, RunRecord
from origami_arm_vs.sim.pinhole import PinholeCamera
from origami_arm_vs.sim.rig_family import image_pose, true_chain_mm
from origami_arm_vs.sim.simulator import ArmSimulator, GroundTruth, SimConfig
from origami_arm_vs.vision.shape import ShapeEstimator

#: Stall: the arm moved less than this (mm, every tendon) over ``stall_time_s`` while a channel
#: sits at a tendon limit and growth is not done.
STALL_MOTION_MM = 0.5
# Capture times closer than this (s) are the same instant (as the simulator's own schedule).
_TIME_EPS = 1e-9


@dataclass(frozen=True)
class WholeBodyConfig:
    """Settings of a whole-body run: ours' controller settings (``loop``) and the speed factor."""

    loop: LoopConfig = field(default_factory=LoopConfig)
    speed_factor: float = 1.0    #: multiplies the servo gain and velocity cap (see the module doc)
    truth_latency: bool = True   #: inner boundaries at each frame's capture instant, with its latency

    def __post_init__(self):
        if not (math.isfinite(self.speed_factor) and self.speed_factor > 0):
            raise ConfigurationError(f"speed factor must be > 0, got {self.speed_factor}")

    def servo_config(self) -> ServoConfig:
        """Each module's servo: ours' settings with gain and cap × the speed factor."""
        s = self.loop.servo
        cfg = replace(s, gain=s.gain * self.speed_factor, v_max_mm_s=s.v_max_mm_s * self.speed_factor)
        return replace(cfg, eta=0.0) if self.loop.freeze_jacobian else cfg


class TruthTape:
    """The simulator's ground truth at each camera capture, keyed by frame index: drive the
    simulator through :meth:`step` and look a frame's truth up by its capture stamp."""

    def __init__(self, sim: ArmSimulator):
        self.sim = sim
        self.rate = sim.config.camera_rate_hz
        self.tape: dict[int, GroundTruth] = {}
        self._record(0)   # frame 0 was captured when the simulator was built

    def _record(self, k: int) -> None:
        self.tape[k] = self.sim.ground_truth()

    def step(self, cmd: np.ndarray, dt: float) -> None:
        """``sim.step(cmd, dt)`` cut at every capture inside it, so each frame's truth is kept."""
        sim = self.sim
        t_end = sim.t + dt
        k = int(math.floor(sim.t * self.rate + 1e-6)) + 1
        while k / self.rate <= t_end + _TIME_EPS:
            sim.step(cmd, max(0.0, k / self.rate - sim.t))
            self._record(k)
            k += 1
        sim.step(cmd, max(0.0, t_end - sim.t))
        for old in [j for j in self.tape if j / self.rate < sim.t - 2.0]:
            del self.tape[old]   # frames arrive within the latency (< 1 s): older truths are never asked for

    def at(self, stamp: float) -> GroundTruth | None:
        """The truth at the capture ``stamp`` (s), or None if it is not on the tape."""
        return self.tape.get(int(round(stamp * self.rate)))


def _stalled(history: deque, at_limit: bool, window_s: float) -> bool:
    """Whether the tendons moved less than ``STALL_MOTION_MM`` over the last ``window_s`` s while
    a channel is at a limit; ``history`` holds (t, lengths (2n,)) of the recent cycles."""
    if not at_limit or len(history) < 2 or history[-1][0] - history[0][0] < window_s - 1e-9:
        return False
    L = np.array([h[1] for h in history])
    return float(np.max(np.ptp(L, axis=0))) < STALL_MOTION_MM


@dataclass
class Setup:
    """What the calibration at rest and the IK gave (:func:`settle_and_plan`)."""

    estimator: ShapeEstimator   #: the shape estimator after the settle frames (its plane's perspective)
    base_pose: Pose             #: estimated base pose (px, rad)
    px_per_mm: float            #: image scale at the base marker
    ik: object = None           #: the IK result (:class:`~origami_arm_vs.model.ik.IKResult`); None if refused
    scales: list = field(default_factory=list)  #: px/mm the IK used per module
    refusal: str | None = None  #: ``RunRecord.failure`` of a refused goal ("unreachable goal (reason): ...")
    start_body_px: np.ndarray = None  #: (k, 2) the true shrunk arm in the image after the settle


def settle_and_plan(sim: ArmSimulator, goal: Pose, cfg: LoopConfig, step=None, obstacles: Sequence = (),
                    clearance_px: float = 0.0) -> Setup:
    """The start every controller of the bench makes: the arm at rest for ``settle_time_s`` (zero
    command, ``step(cmd, dt)``, default ``sim.step``), the base pose and image scale averaged over
    the frames, then the IK to ``goal`` with the nominal geometry and ``ik_margin`` — the same
    steps, in the same order, as :func:`origami_arm_vs.sim.loop.run_closed_loop` (so the desired
    curve is the same as ours' for the same rig). Raises :class:`OrigamiArmError` when no frame
    showed both markers."""
    sc = sim.config
    n = sc.n_modules
    dt = 1.0 / cfg.control_rate_hz
    step = step or sim.step
    estimator = ShapeEstimator(n, sc.base_mount, sc.ee_mount, sc.marker_side_mm)
    seen = []
    while sim.t < cfg.settle_time_s - 1e-9:
        step(np.zeros(2 * n), dt)
        seen += [f for f in sim.poll_frames() if f.base is not None and f.ee is not None]
    if not seen:
        raise OrigamiArmError("no frame with both markers during the settle time: check the camera")
    for f in seen:
        base_v, _ = estimator.observe(f.base_corners_px, f.ee_corners_px)
    px_per_mm = float(np.mean([f.base.px_per_mm for f in seen]))
    base_pose = estimator.base_pose(base_v)
    gt = sim.ground_truth()
    out = Setup(estimator, base_pose, px_per_mm,
                start_body_px=np.vstack([sim.project(a.points(48)) for a in gt.arcs_mm]))
    try:
        out.ik, out.scales = plan_shape(base_pose, goal, sc.geometry, [cfg.ik_margin] * n, estimator.plane,
                                        base_v.pose_at((0.0, 0.0)).position, px_per_mm, obstacles, clearance_px,
                                        shrunk_px=estimator.shrunk_lengths_px(base_v, sc.geometry.length_min_mm))
    except UnreachableGoalError as exc:
        out.refusal = f"unreachable goal ({exc.reason}): {exc}"   # the prefix user_metrics counts
    return out


def run_whole_body(sim: ArmSimulator, goal: Pose, config: WholeBodyConfig | None = None,
                   obstacles: Sequence = (), clearance_px: float = 0.0, snapshot_every_s: float = 4.0) -> RunRecord:
    """Servo every module of the simulated arm to its final features at once, then align the tip
    on ``goal`` (image pose); the same record as :func:`origami_arm_vs.sim.loop.run_closed_loop`."""
    wall0 = time.perf_counter()
    wb = config or WholeBodyConfig()
    cfg = wb.loop
    sc = sim.config
    n = sc.n_modules
    dt = 1.0 / cfg.control_rate_hz
    servo_cfg = wb.servo_config()
    tape = TruthTape(sim)
    restart = JacobianRestart(sc.geometry.offset_mm, 1.0 + cfg.jacobian_gain_error)
    tip_stage = TipStage(cfg.tip_align.limited_as(servo_cfg), n)

    setup = settle_and_plan(sim, goal, cfg, tape.step, obstacles, clearance_px)
    estimator = setup.estimator
    record = RunRecord(goal=goal, base=setup.base_pose, targets=np.zeros((n, 2)), desired=(),
                       px_per_mm=setup.px_per_mm)
    if setup.refusal is not None:
        record.failure = setup.refusal
        return _finish(record, [], wall0)
    targets = np.array(setup.ik.best.shapes, dtype=float)
    scales = setup.scales
    record.targets = targets
    record.desired = setup.ik.best.arcs
    # 2. Every module at once.
    servos = [AdaptiveServo(servo_cfg) for _ in range(n)]
    ref_cfg = cfg.reference
    windows = [deque(maxlen=int(ref_cfg.window)) for _ in range(n)]
    started = False
    rows: list[LoopRow] = []
    moved: deque = deque()
    next_snapshot = sim.t
    outs = [None] * n
    while sim.t < cfg.max_time_s:
        t = sim.t
        fresh: list[list[Measurement]] = [[] for _ in range(n)]
        ee_poses, stamps = [], []
        for frame in sim.poll_frames():
            if frame.base is None or frame.ee is None:
                continue
            truth = tape.at(frame.stamp) if wb.truth_latency else None
            if truth is None:
                truth = sim.ground_truth()   # no latency asked for (or a capture off the tape): the truth of now
            true_bases, true_tips = truth.module_bases_pose_px, truth.module_tips_px
            try:
                base_v, ee_v = estimator.observe(frame.base_corners_px, frame.ee_corners_px)
                ee_pose = estimator.ee_tip_pose(ee_v)
                bases = [estimator.base_pose(base_v)] + [true_bases[i] for i in range(1, n)]
                tips = [true_tips[i] for i in range(n - 1)] + [ee_pose.position]
                arcs = [fit_arc(b, p) for b, p in zip(bases, tips)]
            except OrigamiArmError:
                continue  # a degenerate view or fit is a missing measurement, never a guess
            for i, arc in enumerate(arcs):
                fresh[i].append(Measurement(frame.stamp, (arc.s, arc.kappa)))
            ee_poses.append(ee_pose)
            stamps.append(frame.stamp)
        meas = [Measurement.mean(x) for x in fresh]
        ee_meas = pose_mean(ee_poses) if ee_poses else None

        if not started and all(m is not None for m in meas):
            # Every module starts now, from its measured length (paper §III-D's restart, per module).
            for i in range(n):
                J0 = restart.guess(scales[i], meas[i].f[0], targets[i, 1])
                record.initial_jacobians.append(J0)
                servos[i].activate(J0, targets[i, 0], t)
            record.switch_times = [t] * n
            started = True
        if started and record.growth_time is None:
            for i in range(n):
                if meas[i] is not None and meas[i].valid:
                    s_star, k_star = targets[i]
                    windows[i].append(((meas[i].f[0] - s_star) / s_star, (meas[i].f[1] - k_star) * s_star))
            if all(len(w) == w.maxlen for w in windows):
                err = np.abs([np.mean(np.asarray(w), axis=0) for w in windows])
                if np.all(err[:, 0] < ref_cfg.tol_s) and np.all(err[:, 1] < ref_cfg.tol_theta_rad):
                    record.growth_time = t
                    for i in range(n):
                        tip_stage.remember(i, servos[i].jacobian)
                    try:
                        tip_stage.start(goal, record.desired[0].base, targets, t)
                    except OrigamiArmError as exc:
                        record.failure = f"the tip alignment could not start: {exc}"
                        break
                    record.tip_align_start = t
        aligner = tip_stage.aligner
        if aligner.active and aligner.done and record.done_time is None:
            record.done_time = t
            if not aligner.aligned:
                record.failure = (f"the tip alignment gave up after {tip_stage.config.max_time_s:g} s without "
                                  "reaching the goal within its tolerance")

        lengths = sim.tendon_lengths()
        cmd = np.zeros(2 * n)
        if aligner.active:
            v_tip, _ = aligner.step(t, float(np.mean(stamps)) if ee_meas is not None else None, ee_meas, lengths, dt)
            outs = [s.hold(t, "aligning" if not aligner.done else "hold") for s in servos]
            cmd = v_tip
        elif started:
            outs = [servos[i].step(t, meas[i], targets[i], np.zeros(2), lengths[i], dt) for i in range(n)]
            for i, o in enumerate(outs):
                cmd[2 * i:2 * i + 2] = o.v
        else:
            outs = [s.hold(t, "waiting for features") for s in servos]

        # Stall: held at a tendon limit and no longer moving, short of the target (no re-plan here).
        moved.append((t, lengths.reshape(-1).copy()))
        while moved and moved[-1][0] - moved[0][0] > cfg.stall_time_s + 1e-9:
            moved.popleft()
        at_limit = any(bool(np.any(o.at_limit)) for o in outs)
        if started and record.growth_time is None and _stalled(moved, at_limit, cfg.stall_time_s):
            stuck = [i + 1 for i, o in enumerate(outs) if np.any(o.at_limit)]
            record.failure = (f"module(s) {stuck} held at a tendon limit short of the target: the whole-body "
                              "servo has no re-plan")
            break

        gt = sim.ground_truth()
        body = np.vstack([sim.project(a.points(64)) for a in gt.arcs_mm])
        last = outs[-1]
        rows.append(LoopRow(
            t=t, active=n - 1, f_meas=meas[-1].f if meas[-1] is not None else (np.nan, np.nan),
            f_ref=targets[-1].copy(), fdot_ref=np.zeros(2), error=last.error, v=cmd, jacobian=last.jacobian,
            updated=any(o.updated for o in outs), saturated=last.saturated, status=last.status, growing=False,
            true_features=gt.features_px, deviation_px=float(np.max(distance_to_chain(body, record.desired))),
            tendon_mm=gt.tendon_lengths_mm, noise=servos[-1].noise(),
            clearance_px=_clearance(body, obstacles), clearance_grown_px=_clearance(body, obstacles),
            meas_stamp=meas[-1].stamp if meas[-1] is not None else np.nan,
            tip_meas_err=(np.nan, np.nan) if ee_meas is None else tip_error(goal, Pose(*ee_meas))))
        if t >= next_snapshot - 1e-9:
            record.snapshots.append((t, [sim.project(a.points(48)).tolist() for a in gt.arcs_mm]))
            next_snapshot += snapshot_every_s
        if record.done_time is not None and t - record.done_time >= cfg.hold_time_s:
            break
        tape.step(cmd, dt)
    gt = sim.ground_truth()
    record.snapshots.append((sim.t, [sim.project(a.points(48)).tolist() for a in gt.arcs_mm]))
    if record.done_time is None and record.failure is None:
        state = "growth done, tip not aligned" if record.growth_time is not None else "features not converged"
        record.failure = f"did not converge within {cfg.max_time_s} s ({state})"
    return _finish(record, rows, wall0)


def _clearance(body_px: np.ndarray, obstacles) -> float:
    """Least signed distance (px) of the true backbone points to any obstacle (NaN: none)."""
    if not obstacles:
        return float("nan")
    return min(float(np.min(ob.distance(body_px))) for ob in obstacles)


def _finish(record: RunRecord, rows: list[LoopRow], wall0: float) -> RunRecord:
    """Stack the rows into the record's arrays (each ``LoopRow`` field is a ``RunRecord`` field)."""
    if rows:
        cols = LoopRow(*zip(*rows))
        for name in LoopRow._fields:
            col = getattr(cols, name)
            setattr(record, name, list(col) if name == "status" else np.array(col))
    record.wall_time_s = time.perf_counter() - wall0
    return record


def whole_body_deviation(record: RunRecord, sim_cfg: SimConfig, points_per_module: int = 64) -> dict:
    """Two readings of the body deviation for a run that grows every module at once (px, ground
    truth; ``None`` when the run never started), reported beside ``user_metrics``' ``body_dev_px``:

    * ``start_body_dev_px`` — the body deviation (as :func:`user_metrics` measures it for this
      record: the whole arm against the desired curve with the last module's followable part) in
      the first cycle, when the arm is still shrunk and straight. No controller moves the arm
      before then, so this much of the deviation is the shrunk state itself, not the servo.
    * ``chained_body_dev_px`` — over the same window as ``body_dev_px``, the largest distance of
      the whole true body to a *chain of followable arcs*: module ``m``'s arc starts at the tip of
      module ``m - 1``'s followable arc (module 1's at the desired base), has the module's current
      true image length (capped at ``s*``) and the desired curvature clipped to what its tendons
      allow at that length (:func:`origami_arm_vs.model.sweep.followable_arc`). It asks whether every module is
      bent as far towards its target as its length allows, wherever it is — not whether the body
      lies on the drawn curve. A shrunk arm scores 0 here.
    """
    out = {"start_body_dev_px": None, "chained_body_dev_px": None}
    if record.t is None or len(record.t) == 0 or not record.desired or not record.switch_times:
        return out
    camera = PinholeCamera(sim_cfg.intrinsics, sim_cfg.camera_pose)
    g = sim_cfg.geometry
    geoms = [TendonGeometry(float(d), g.length_min_mm, g.length_max_mm) for d in sim_cfg.true_offsets_mm]
    t = np.asarray(record.t, dtype=float)
    end = next((x for x in (record.growth_time, record.done_time) if x is not None), t[-1])
    window = np.flatnonzero((t >= record.switch_times[0] - 1e-9) & (t <= end + 1e-9))
    n = sim_cfg.n_modules
    chained = []
    for j, k in enumerate(window):
        arcs = true_chain_mm(sim_cfg, record.tendon_mm[k])
        body = np.vstack([camera.project(a.points(points_per_module)) for a in arcs])
        image = [fit_arc(image_pose(camera, a.base), camera.project(a.point(a.s)[None, :])[0]) for a in arcs]
        if j == 0:
            last = n - 1
            out["start_body_dev_px"] = body_deviation_px(body, record.desired, last, image[last].s,
                                                         geoms[last].theta_range(arcs[last].s))
        curve, base = [], record.desired[0].base
        for m in range(n):
            want = record.desired[m]
            arc = followable_arc(Arc(base, want.s, want.kappa), image[m].s, geoms[m].theta_range(arcs[m].s))
            curve.append(arc)
            base = arc.tip()
        chained.append(float(np.max(distance_to_chain(body, curve))))
    out["chained_body_dev_px"] = max(chained) if chained else None
    return out
