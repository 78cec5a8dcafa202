"""The whole grow-to-shape loop in one process, no ROS: the core the nodes wrap, run end to end.

goal → image-space IK → grow module 1 → switch → grow module 2 → align the tip → hold (doc/design.md
§3, §4). The
controller side sees only what the nodes will see: marker poses in frames that arrive late and
sometimes not at all, the tendon lengths the driver reports, and one click on module 1's tip. The
plant (:mod:`origami_arm_vs.sim.simulator`) is stepped between control cycles; its ground truth is
recorded beside every cycle but never fed back. The growth rules (coast/freeze, stall → re-plan,
Jacobian restart) are those of :mod:`origami_arm_vs.control.grow`, which the nodes call too.

Time base: simulated seconds from the start of the run. Image quantities in px; tendon in mm.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Sequence

import numpy as np

from origami_arm_vs.model.arc import Arc, Pose, arcs_points, distance_to_chain
from origami_arm_vs.errors import OrigamiArmError, UnreachableGoalError
from origami_arm_vs.model.planner import plan_shape
from origami_arm_vs.control.grow import CoastRule, JacobianRestart, SERVOING, StallRule
from origami_arm_vs.control.reference import ReferenceConfig
from origami_arm_vs.control.sequencer import GrowSequencer, Phase, SequencerConfig
from origami_arm_vs.control.servo import AdaptiveServo, Measurement, ServoConfig
from origami_arm_vs.control.tip_align import TipAlignConfig, TipStage, pose_mean, tip_error
from origami_arm_vs.vision.shape import ShapeEstimator, calibrate_tip_offset
from origami_arm_vs.sim.simulator import ArmSimulator


@dataclass(frozen=True)
class LoopConfig:
    """Controller-side settings of a closed-loop run (the plant's are in ``SimConfig``)."""

    control_rate_hz: float = 10.0        #: control cycle rate (paper §V-A: 10 Hz)
    max_time_s: float = 150.0            #: give up (not converged) after this much simulated time
    hold_time_s: float = 4.0             #: keep holding after the last switch rule fired (s)
    settle_time_s: float = 2.0           #: zero command at start, frames averaged for calibration
    switch_settle_s: float = 2.0         #: at a switch, stop this long and measure the module at rest
    coast_s: float = 0.4                 #: frames captured this soon after the stop are not "at rest"
    ik_margin: float = 0.08              #: shrink the tendon range by this fraction at both ends
                                         #: (perspective, model error)
    jacobian_gain_error: float = 0.0     #: J0 = (1 + this) x the nominal guess (experiments)
    tip_click_noise_px: float = 0.0      #: σ of the simulated user's tip click (px)
    freeze_jacobian: bool = False        #: baseline: no adaptation (eta forced to 0)
    stall_time_s: float = 3.0            #: grown but held at a tendon limit this long → re-plan
    replan_margin_step: float = 0.05     #: each re-plan shrinks that module's IK margin by this much
    max_replans: int = 3                 #: per module; then the goal is reported out of reach
    #: at each switch, plan the remaining modules again from the measured tip pose of the module
    #: just finished (doc/design.md §4): its tip heading differs from the planned one by the
    #: perspective of the image circle, and the next module's length multiplies that at the goal
    replan_at_switch: bool = True
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    tip_align: TipAlignConfig = field(default_factory=TipAlignConfig)  #: final stage (tendon limits: the servo's)


class LoopRow(NamedTuple):
    """One control cycle of a run, as :class:`RunRecord` stacks it (M modules)."""

    t: float                   #: control time (s)
    active: int                #: active module index
    f_meas: tuple              #: (2,) measured [s px, kappa 1/px] of the active module (NaN: none)
    f_ref: np.ndarray          #: (2,) reference features (px, 1/px)
    fdot_ref: np.ndarray       #: (2,) their rates (px/s, 1/(px s))
    error: np.ndarray          #: (2,) servo error, predicted to now (px, 1/px)
    v: np.ndarray              #: (2M,) tendon velocity command (mm/s)
    jacobian: np.ndarray       #: (2, 2) J of the active module (unscaled)
    updated: bool              #: the Jacobian was updated this cycle
    saturated: np.ndarray      #: (2,) active channels saturated/clipped
    status: str                #: servo status
    growing: bool              #: the reference was moving
    true_features: np.ndarray  #: (M, 2) ground-truth image features per module (px, 1/px)
    deviation_px: float        #: max distance of the grown body to the desired shape (px)
    tendon_mm: np.ndarray      #: (M, 2) true tendon lengths (mm)
    noise: np.ndarray          #: (2,) servo's feature-noise estimate [σ_s / L, σ_kappa L]
    clearance_px: float        #: least signed distance of the true backbone to the obstacles (px; NaN: none)
    clearance_grown_px: float  #: the same for modules 1..active only (px; NaN: none)
    meas_stamp: float          #: capture stamp of the measurement (s; NaN: none)
    tip_meas_err: tuple        #: measured EE pose vs goal: (px, deg); NaN: no frame this cycle


@dataclass
class RunRecord:
    """Everything one run did, cycle by cycle (arrays have one row per control cycle)."""

    goal: Pose
    base: Pose                           #: estimated base pose at start (px)
    targets: np.ndarray                  #: (M, 2) final features (s*, kappa*) per module
    desired: tuple[Arc, ...]             #: desired shape (px)
    px_per_mm: float                     #: image scale estimated at start
    t: np.ndarray = None                 #: (n,) s
    active: np.ndarray = None            #: (n,) active module index
    f_meas: np.ndarray = None            #: (n, 2) measured features of the active module (NaN: none)
    meas_stamp: np.ndarray = None        #: (n,) capture stamp of that measurement (s; NaN: none), to
                                         #: compare it with the ground truth of its own moment
    f_ref: np.ndarray = None             #: (n, 2)
    fdot_ref: np.ndarray = None          #: (n, 2)
    error: np.ndarray = None             #: (n, 2) servo error, predicted to now (px, 1/px)
    v: np.ndarray = None                 #: (n, 2M) tendon velocity command (mm/s)
    jacobian: np.ndarray = None          #: (n, 2, 2) J of the active module (unscaled)
    updated: np.ndarray = None           #: (n,) Jacobian updated this cycle
    saturated: np.ndarray = None         #: (n, 2) active channels saturated/clipped
    status: list = None                  #: (n,) servo status strings
    growing: np.ndarray = None           #: (n,) the reference was moving
    true_features: np.ndarray = None     #: (n, M, 2) ground-truth image features per module
    deviation_px: np.ndarray = None      #: (n,) max distance of the grown body to the desired shape
    noise: np.ndarray = None             #: (n, 2) servo's feature-noise estimate [σ_s / L, σ_kappa L]
    tendon_mm: np.ndarray = None         #: (n, M, 2) true tendon lengths
    clearance_px: np.ndarray = None      #: (n,) least signed distance of the whole true backbone to the obstacles
                                         #: (px; NaN without obstacles)
    clearance_grown_px: np.ndarray = None  #: (n,) the same for modules 1..active only (the still-shrunk ones left out)
    tip_meas_err: np.ndarray = None      #: (n, 2) measured end-effector pose vs goal (px, deg; NaN: no frame),
                                         #: what the nodes report in controller_state
    switch_times: list = field(default_factory=list)  #: activation time of each module (s)
    growth_time: float | None = None     #: when the last module's switch rule fired: growth done (s)
    done_time: float | None = None       #: when the final state was reached: the tip aligned (or given up on
                                         #: after its max time), or growth done when alignment is off (s)
    snapshots: list = field(default_factory=list)     #: [(t, body_px (k, 2), module index per point)]
    failure: str | None = None           #: why the run could not start or finish, if it did not
    replans: list = field(default_factory=list)       #: [(t, module, new targets)] after stalls
    initial_jacobians: list = field(default_factory=list)  #: J0 each module was (re)started with
    tip_align_start: float | None = None  #: when the tip alignment started (s; None: it did not)
    wall_time_s: float = 0.0


class GrowToShape:
    """The controller side of the loop: calibration, IK, sequencing, servo (no plant inside)."""

    def __init__(self, sim: ArmSimulator, config: LoopConfig):
        self.sim = sim
        self.config = config
        sc = sim.config
        self.n = sc.n_modules
        self.geometry = sc.geometry  # nominal geometry: what the user believes, not the truth
        servo_cfg = config.servo
        if config.freeze_jacobian:
            servo_cfg = replace(servo_cfg, eta=0.0)
        self.servo = AdaptiveServo(servo_cfg)
        self.estimator = ShapeEstimator(self.n, sc.base_mount, sc.ee_mount, sc.marker_side_mm)
        self.px_per_mm = float("nan")
        self.module_px_per_mm: list[float] = []
        self.margins = [config.ik_margin] * self.n
        self.coast = CoastRule(config.coast_s)
        self.stall = StallRule(config.stall_time_s, config.replan_margin_step, config.max_replans)
        self.restart = JacobianRestart(self.geometry.offset_mm, 1.0 + config.jacobian_gain_error)
        self.tip = TipStage(config.tip_align.limited_as(servo_cfg), self.n)

    def plan(self, start: Pose, goal: Pose, base_view, obstacles=(), clearance_px: float = 0.0,
             first: int = 0):
        """Desired shape of modules ``first..n-1`` from ``start`` (:func:`plan_shape`)."""
        # Shrunk modules sit on the straight line from the base only before anything has grown.
        shrunk = self.estimator.shrunk_lengths_px(base_view, self.geometry.length_min_mm) if first == 0 else None
        ik, scales = plan_shape(start, goal, self.geometry, self.margins[first:], self.estimator.plane,
                                base_view.pose_at((0.0, 0.0)).position, self.px_per_mm, obstacles, clearance_px,
                                shrunk_px=shrunk)
        if not self.module_px_per_mm:
            self.module_px_per_mm = [self.px_per_mm] * self.n
        self.module_px_per_mm[first:] = scales
        return ik

    def initial_jacobian(self, module: int, s_start_px: float, kappa_star_px: float) -> np.ndarray:
        """J0 of a module at its own image scale (:meth:`JacobianRestart.guess`)."""
        return self.restart.guess(self.module_px_per_mm[module], s_start_px, kappa_star_px)


def run_closed_loop(sim: ArmSimulator, goal: Pose, config: LoopConfig | None = None,
                    obstacles: Sequence = (), clearance_px: float = 0.0,
                    snapshot_every_s: float = 4.0, rng_seed: int = 0) -> RunRecord:
    """Grow the simulated arm to ``goal`` (image pose) and record every control cycle."""
    wall0 = time.perf_counter()
    cfg = config or LoopConfig()
    ctl = GrowToShape(sim, cfg)
    n = ctl.n
    dt = 1.0 / cfg.control_rate_hz
    rng = np.random.default_rng(rng_seed)

    # 1. Shrunk arm at rest: the base pose, the image scale and the tip click, averaged over frames.
    seen = []
    while sim.t < cfg.settle_time_s - 1e-9:
        sim.step(np.zeros(2 * n), dt)
        seen += [f for f in sim.poll_frames() if f.base is not None and f.ee is not None]
    if not seen:
        raise OrigamiArmError("no frame with both markers during the settle time: check the camera")
    for f in seen:
        base_v, _ = ctl.estimator.observe(f.base_corners_px, f.ee_corners_px)
    # The simulated user clicks on a still image of the shrunk arm; the EE view it is measured in is
    # the mean over the settle frames, so one frame's corner noise does not become a constant bias.
    ee_v = ctl.estimator.ee_view(np.mean([f.ee_corners_px for f in seen], axis=0))
    ctl.px_per_mm = float(np.mean([f.base.px_per_mm for f in seen]))
    base_pose = ctl.estimator.base_pose(base_v)
    click = sim.shrunk_tip_click_px() + rng.normal(0.0, cfg.tip_click_noise_px, 2)
    for i in range(n - 1):
        # Modules beyond 1 would need their own clicks; the simulated user clicks them the same way.
        tip_i = click if i == 0 else sim.ground_truth().module_tips_px[i]
        ctl.estimator.set_tip_offset(calibrate_tip_offset(i, ee_v, tip_i))

    record = RunRecord(goal=goal, base=base_pose, targets=np.zeros((n, 2)), desired=(),
                       px_per_mm=ctl.px_per_mm)
    try:
        ik = ctl.plan(base_pose, goal, base_v, obstacles, clearance_px)
    except UnreachableGoalError as exc:
        record.failure = f"unreachable goal ({exc.reason}): {exc}"
        return _finish(record, [], wall0)
    record.targets = np.array(ik.best.shapes, dtype=float)
    record.desired = ik.best.arcs

    # 2. Grow.
    first = ctl.estimator.fit_active(base_v, ee_v)
    seq = GrowSequencer(SequencerConfig(cfg.reference, cfg.switch_settle_s))
    seq.set_targets(record.targets)
    t0 = sim.t
    seq.start(t0, first.s)

    rows = []
    grown_vs_desired = []   # per cycle: (true arcs of modules 1..active, desired shape), see _deviations
    last_arc = first
    next_snapshot = t0
    stalled_for = 0.0
    replans_done = [0] * n
    active_servo = -1
    while sim.t < cfg.max_time_s:
        t = sim.t
        frames = [f for f in sim.poll_frames() if f.base is not None and f.ee is not None]
        fresh = []
        ee_poses = []
        views = None
        for frame in frames:
            try:
                v_now = ctl.estimator.observe(frame.base_corners_px, frame.ee_corners_px)
                arc = ctl.estimator.fit_active(*v_now)
            except OrigamiArmError:
                continue  # a degenerate fit is a missing measurement, never a guess
            if ctl.coast.coasting(seq.stopped_at, frame.stamp):
                # Captured while the module was still coasting: its tip pose must not become the
                # next module's base.
                ctl.estimator.forget_recent_tips()
            views, last_arc = v_now, arc
            fresh.append(Measurement(frame.stamp, (arc.s, arc.kappa)))
            ee_poses.append(ctl.estimator.ee_tip_pose(v_now[1]))
        meas = Measurement.mean(fresh)
        ee_meas = pose_mean(ee_poses) if ee_poses else None
        state = seq.update(t, len(ctl.estimator.frozen), None if meas is None else meas.f)
        if ctl.coast.freeze_due(len(ctl.estimator.frozen), state.active):
            ctl.estimator.freeze(last_arc)
            meas = None
            if views is not None:
                last_arc = ctl.estimator.fit_active(*views)
                meas = Measurement(fresh[-1].stamp, (last_arc.s, last_arc.kappa))
                state = seq.update(t, len(ctl.estimator.frozen), meas.f)
        holding = state.phase == Phase.HOLDING
        if holding and record.growth_time is None:
            record.growth_time = t
        i = state.active
        if ctl.tip.due(holding):
            ctl.tip.remember(i, ctl.servo.jacobian)
            try:
                ctl.tip.start(goal, record.desired[0].base, record.targets, t)
            except OrigamiArmError as exc:
                record.failure = f"the tip alignment could not start: {exc}"
                break
            record.tip_align_start = t
        if holding and record.done_time is None and (ctl.tip.aligner.done or not ctl.tip.config.enabled):
            record.done_time = t
            if ctl.tip.config.enabled and not ctl.tip.aligner.aligned:
                record.failure = (f"the tip alignment gave up after {ctl.tip.config.max_time_s:g} s without "
                                  "reaching the goal within its tolerance")
        if ctl.restart.due(state.phase, i, active_servo):
            # A module starts growing: the Jacobian restarts from its guess (paper §III-D).
            if active_servo >= 0:
                ctl.tip.remember(active_servo, ctl.servo.jacobian)
            if i > 0 and cfg.replan_at_switch:
                _replan_from_measured_tip(ctl, record, seq, goal, base_v, obstacles, clearance_px, t, last_arc.s)
            record.initial_jacobians.append(ctl.initial_jacobian(i, last_arc.s, record.targets[i, 1]))
            ctl.servo.activate(record.initial_jacobians[-1], record.targets[i, 0], t)
            record.switch_times.append(t)
            active_servo = i
        lengths = sim.tendon_lengths()
        cmd = np.zeros(2 * n)
        if ctl.tip.aligner.active:
            # Growth is done: every channel servos the measured end-effector pose (doc/design.md §3).
            # The mean stamp as sum / len, as Measurement.mean takes it (a few frames: numpy's order).
            mean_stamp = None if ee_meas is None else sum(m.stamp for m in fresh) / len(fresh)
            v_tip, _ = ctl.tip.aligner.step(t, mean_stamp, ee_meas, lengths, dt)
            out = ctl.servo.hold(t, "aligning" if not ctl.tip.aligner.done else "hold")
            cmd = v_tip
        elif state.phase in SERVOING:
            out = ctl.servo.step(t, meas, state.f_ref, state.fdot_ref, lengths[i], dt)
        else:
            out = ctl.servo.hold(t, "switching")
        stalled_for = ctl.stall.clock(stalled_for, state.phase, bool(out.at_limit.any()), dt)
        if ctl.stall.expired(stalled_for):
            # The real module sits at a tendon limit short of its target: the px limits the IK
            # used were optimistic (perspective, tendon offset). Re-plan with a wider margin for it.
            stalled_for = 0.0
            if not ctl.stall.may_replan(i, n, replans_done[i]):
                record.failure = ctl.stall.why_not(i, n)
                break
            replans_done[i] += 1
            ctl.margins[i] = ctl.stall.widened(ctl.margins[i])
            start_pose = base_pose if i == 0 else ctl.estimator.frozen_tips[-1]
            try:
                ik = ctl.plan(start_pose, goal, base_v, obstacles, clearance_px, first=i)
            except UnreachableGoalError as exc:
                record.failure = f"module {i + 1} stalled and no re-plan reaches the goal ({exc.reason}): {exc}"
                break
            record.targets[i:] = np.array(ik.best.shapes, dtype=float)
            record.desired = tuple(ctl.estimator.frozen) + ik.best.arcs if i else ik.best.arcs
            seq.retarget(t, record.targets[i:], last_arc.s)
            record.replans.append((t, i, record.targets[i:].tolist()))
        if not ctl.tip.aligner.active:
            cmd[2 * i:2 * i + 2] = out.v

        gt = sim.ground_truth()
        grown_vs_desired.append((gt.arcs_mm[:i + 1], record.desired))
        rows.append(LoopRow(
            t=t, active=i, f_meas=meas.f if meas is not None else (np.nan, np.nan), f_ref=state.f_ref,
            fdot_ref=state.fdot_ref, error=out.error, v=cmd, jacobian=out.jacobian, updated=out.updated,
            saturated=out.saturated, status=out.status, growing=state.phase == Phase.GROWING,
            true_features=gt.features_px, deviation_px=math.nan, tendon_mm=gt.tendon_lengths_mm,
            noise=ctl.servo.noise(), clearance_px=_clearance(sim, gt.arcs_mm, obstacles),
            clearance_grown_px=_clearance(sim, gt.arcs_mm[:i + 1], obstacles),
            meas_stamp=meas.stamp if meas is not None else np.nan,
            tip_meas_err=_tip_error(goal, ee_meas)))
        if t >= next_snapshot - 1e-9:
            record.snapshots.append((t, [g.tolist() for g in _all_modules_px(sim, gt)]))
            next_snapshot += snapshot_every_s
        if record.done_time is not None and t - record.done_time >= cfg.hold_time_s:
            break
        sim.step(cmd, dt)
    gt = sim.ground_truth()
    record.snapshots.append((sim.t, [g.tolist() for g in _all_modules_px(sim, gt)]))
    if record.done_time is None and record.failure is None:
        record.failure = f"did not converge within {cfg.max_time_s} s (module {seq.active + 1} active)"
    rows = [row._replace(deviation_px=d) for row, d in zip(rows, _deviations(sim, grown_vs_desired))]
    return _finish(record, rows, wall0)


#: True backbone points per grown module for ``RunRecord.deviation_px``.
DEVIATION_POINTS = 64


def _deviations(sim: ArmSimulator, grown_vs_desired: list) -> list[float]:
    """``deviation_px`` of every cycle: the largest distance (px) of the true grown body
    (``DEVIATION_POINTS`` per module, projected) to that cycle's desired shape.

    Ground truth for the record only, nothing in the loop reads it, so it is evaluated once after
    the run: the cycles that share a desired shape and a number of grown modules in one batch of
    numpy calls (per cycle it was a fifth of the loop's time). Same points and distances as per cycle."""
    out: list[float] = []
    k = 0
    while k < len(grown_vs_desired):
        arcs, desired = grown_vs_desired[k]
        end = k + 1
        while end < len(grown_vs_desired) and grown_vs_desired[end][1] is desired \
                and len(grown_vs_desired[end][0]) == len(arcs):
            end += 1
        batch = [a for grown, _ in grown_vs_desired[k:end] for a in grown]
        points = sim.project(arcs_points(batch, DEVIATION_POINTS).reshape(-1, 2))
        dist = distance_to_chain(points, desired).reshape(end - k, -1)
        out += np.max(dist, axis=1).tolist()
        k = end
    return out


def _replan_from_measured_tip(ctl: GrowToShape, record: RunRecord, seq: GrowSequencer, goal: Pose, base_v,
                              obstacles, clearance_px: float, t: float, s_start_px: float) -> None:
    """Modules ``i..`` planned again from module ``i-1``'s frozen tip pose, ``i`` the one starting now.
    A goal the new start cannot reach keeps the plan it had (the tip alignment still ends on the goal)."""
    i = seq.active
    try:
        ik = ctl.plan(ctl.estimator.frozen_tips[-1], goal, base_v, obstacles, clearance_px, first=i)
    except UnreachableGoalError:
        return
    record.targets[i:] = np.array(ik.best.shapes, dtype=float)
    record.desired = tuple(record.desired[:i]) + ik.best.arcs
    seq.retarget(t, record.targets[i:], s_start_px)
    record.replans.append((t, i, record.targets[i:].tolist()))


def _tip_error(goal: Pose, ee) -> tuple[float, float]:
    """Measured end-effector pose [u, v, psi] against the goal: (px, deg); NaN without a frame."""
    return (float("nan"), float("nan")) if ee is None else tip_error(goal, Pose(*ee))


def _clearance(sim: ArmSimulator, arcs_mm, obstacles) -> float:
    """Ground truth: least signed distance (px) of the true backbone of ``arcs_mm`` to any obstacle."""
    if not obstacles:
        return float("nan")
    body = np.vstack([sim.project(a.points(64)) for a in arcs_mm])
    return min(float(np.min(ob.distance(body))) for ob in obstacles)


def _all_modules_px(sim: ArmSimulator, gt) -> list[np.ndarray]:
    return [sim.project(a.points(48)) for a in gt.arcs_mm]


def _finish(record: RunRecord, rows: list[LoopRow], wall0: float) -> RunRecord:
    if rows:
        cols = LoopRow(*zip(*rows))  # each field: that field of every cycle, in order
        record.t = np.array(cols.t)
        record.active = np.array(cols.active, dtype=int)
        record.f_meas = np.array(cols.f_meas, dtype=float)
        record.f_ref = np.array(cols.f_ref)
        record.fdot_ref = np.array(cols.fdot_ref)
        record.error = np.array(cols.error)
        record.v = np.array(cols.v)
        record.jacobian = np.array(cols.jacobian)
        record.updated = np.array(cols.updated, dtype=bool)
        record.saturated = np.array(cols.saturated, dtype=bool)
        record.status = list(cols.status)
        record.growing = np.array(cols.growing, dtype=bool)
        record.true_features = np.array(cols.true_features)
        record.deviation_px = np.array(cols.deviation_px)
        record.tendon_mm = np.array(cols.tendon_mm)
        record.noise = np.array(cols.noise)
        record.clearance_px = np.array(cols.clearance_px, dtype=float)
        record.clearance_grown_px = np.array(cols.clearance_grown_px, dtype=float)
        record.meas_stamp = np.array(cols.meas_stamp, dtype=float)
        record.tip_meas_err = np.array(cols.tip_meas_err, dtype=float)
    record.wall_time_s = time.perf_counter() - wall0
    return record
