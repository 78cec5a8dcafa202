"""A randomized family of simulated rigs, and the one nominal rig the demo runs (issue 12, item 4).

A *rig* is everything the plant is (a :class:`~origami_arm_vs.sim.simulator.SimConfig`: tendons,
actuators, camera, markers, noise) plus one goal that this very rig can reach. The controller is
tuned on none of it; a benchmark draws one rig per goal from :class:`FamilyRanges` with a fixed seed.

What is drawn, per rig (units in the field names; a range ``(lo, hi)`` is drawn uniformly):

* per module: tendon offset error (fraction of the nominal ``d``) and actuator gain error;
* one actuator lag ``tau``, one dead band (both channels of every module alike);
* the camera: tilt, pan and roll about the point it looks at, focal length (``fx = fy``, principal
  point at the image centre), distance to the robot plane, frame rate; and where it looks, as an
  offset from the base along and across the base tangent (a user frames the arm, not the goal);
* per-frame latency: the rig's own ``(min, max)`` inside the latency range, each frame ``U(min, max)``;
* the printed marker side, one for both markers;
* both marker mounts: the marker centre is off the backbone by ``mount_across_mm`` across the
  tangent, or centred on it (a ``mount_centred_fraction`` of the mounts); the end-effector marker
  keeps the nominal 20 mm ahead of the tip;
* corner noise σ.

Reachable and visible, by the drawn rig's own truth: the goal comes from tendon lengths drawn
``goal_inner_margin_mm`` inside the limits, through the *true* tendon offsets, the chain from the
true base and the drawn camera (the true tip's image pose, heading of its imaged tangent). A goal
is kept only if every corner of both markers stays ``image_margin_px`` inside the image on two
paths from the shrunk arm to it, module after module: lengths moving linearly (bend while growing)
and straight growth then bend. Otherwise another goal is drawn, and after ``goal_attempts`` a new
rig (:attr:`Rig.redraws` counts them), so a zoomed-in camera gets shorter goals, not a blind one.

Reproducible: rig ``index`` of ``seed`` depends on ``(seed, index)`` only (its own generator), so
rig 7 is the same whether 10 or 50 are drawn. Frames and units as in :mod:`.simulator` and
:mod:`.pinhole` (world mm, image px, heading ``atan2(dv, du)``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.model.arc import Pose, chain
from origami_arm_vs.model.tendon import shape_from_lengths
from origami_arm_vs.sim.pinhole import CameraPose, Intrinsics, PinholeCamera
from origami_arm_vs.sim.simulator import SimConfig
from origami_arm_vs.vision.marker import MarkerMount, marker_corners

#: Fields of :class:`FamilyRanges` that are ``(lo, hi)`` ranges (the rest are settings of the draw).
RANGE_FIELDS = ("offset_error", "actuator_gain_error", "actuator_tau_s", "dead_band_mm_s", "tilt_deg",
                "pan_deg", "roll_deg", "focal_px", "distance_mm", "camera_rate_hz", "latency_s",
                "marker_side_mm", "mount_across_mm", "pixel_noise_px", "target_along_mm",
                "target_across_mm")


@dataclass(frozen=True)
class FamilyRanges:
    """The ranges rigs are drawn from. Defaults: at least as wide as issue 12's table."""

    offset_error: tuple[float, float] = (-0.20, 0.20)        #: per module, fraction of the nominal offset
    actuator_gain_error: tuple[float, float] = (-0.25, 0.25)  #: per module, fraction
    actuator_tau_s: tuple[float, float] = (0.05, 0.20)
    dead_band_mm_s: tuple[float, float] = (0.0, 0.3)
    tilt_deg: tuple[float, float] = (-20.0, 20.0)
    pan_deg: tuple[float, float] = (-20.0, 20.0)
    roll_deg: tuple[float, float] = (-180.0, 180.0)           #: any roll
    focal_px: tuple[float, float] = (600.0, 1100.0)
    distance_mm: tuple[float, float] = (450.0, 850.0)
    camera_rate_hz: tuple[float, float] = (10.0, 30.0)
    latency_s: tuple[float, float] = (0.05, 0.15)             #: each frame's latency lies in here
    marker_side_mm: tuple[float, float] = (20.0, 40.0)
    mount_across_mm: tuple[float, float] = (-15.0, 15.0)      #: marker centre off the backbone (mm)
    pixel_noise_px: tuple[float, float] = (0.0, 0.5)          #: corner noise σ
    target_along_mm: tuple[float, float] = (150.0, 260.0)     #: optical axis hits the plane this far from the base,
                                                              #: along its tangent ...
    target_across_mm: tuple[float, float] = (-60.0, 60.0)     #: ... and this far across it
    mount_centred_fraction: float = 0.25    #: share of the mounts drawn exactly centred on the backbone
    goal_inner_margin_mm: float = 12.0      #: goal tendon lengths stay this far inside the limits
    image_margin_px: float = 20.0           #: marker corners stay this far inside the image on the way
    goal_attempts: int = 200                #: goals tried per drawn rig before the rig is redrawn
    rig_attempts: int = 50                  #: rigs tried before the family is declared unusable

    def __post_init__(self):
        for name in RANGE_FIELDS:
            r = tuple(float(x) for x in getattr(self, name))
            if len(r) != 2 or not all(math.isfinite(x) for x in r) or r[0] > r[1]:
                raise ConfigurationError(f"range {name} must be finite (lo, hi) with lo <= hi, "
                                         f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, r)
        checks = {
            "offset_error": self.offset_error[0] > -1.0, "actuator_gain_error": self.actuator_gain_error[0] > -1.0,
            "actuator_tau_s": self.actuator_tau_s[0] >= 0.0, "dead_band_mm_s": self.dead_band_mm_s[0] >= 0.0,
            "tilt_deg": max(map(abs, self.tilt_deg)) < 89.0, "pan_deg": max(map(abs, self.pan_deg)) < 89.0,
            "focal_px": self.focal_px[0] > 0.0, "distance_mm": self.distance_mm[0] > 0.0,
            "camera_rate_hz": self.camera_rate_hz[0] > 0.0, "latency_s": self.latency_s[0] >= 0.0,
            "marker_side_mm": self.marker_side_mm[0] > 0.0, "pixel_noise_px": self.pixel_noise_px[0] >= 0.0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ConfigurationError(f"family range(s) {bad} outside what the simulator accepts: {self!r}")
        if not 0.0 <= self.mount_centred_fraction <= 1.0:
            raise ConfigurationError(f"mount_centred_fraction must be in [0, 1], got {self.mount_centred_fraction}")
        if self.goal_attempts < 1 or self.rig_attempts < 1:
            raise ConfigurationError("goal_attempts and rig_attempts must be >= 1")

    def to_json(self) -> dict:
        """The ranges as a JSON-ready dict (``headline.json``'s ``"family"``); ranges as ``[lo, hi]``."""
        return {f.name: (list(v) if isinstance(v, tuple) else v)
                for f in dataclasses.fields(self) for v in (getattr(self, f.name),)}

    @classmethod
    def from_json(cls, data: dict) -> "FamilyRanges":
        """Inverse of :meth:`to_json` (unknown keys are an error)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigurationError(f"unknown family key(s) {unknown}; known: {sorted(names)}")
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})


@dataclass(frozen=True)
class Rig:
    """One drawn (or the nominal) rig with its goal.

    ``goal`` is the image pose (px, rad) of the end-effector backbone point; ``goal_lengths_mm``
    the true tendon lengths (n_modules, 2) that put the true tip there (``None`` for a goal
    given by hand); ``redraws`` how many rigs were rejected before this one (no goal kept the
    markers in the image).
    """

    name: str
    sim: SimConfig
    goal: Pose
    goal_lengths_mm: Optional[tuple[tuple[float, float], ...]] = None
    redraws: int = 0

    def describe(self) -> dict:
        """The drawn quantities, JSON-ready (for reports: which rig broke what)."""
        c = self.sim
        cam, k = c.camera_pose, c.intrinsics
        return {
            "name": self.name, "seed": c.seed, "redraws": self.redraws,
            "offset_error": list(c.offset_error), "actuator_gain_error": list(c.actuator_gain_error),
            "actuator_tau_s": c.actuator_tau_s, "dead_band_mm_s": c.dead_band_mm_s,
            "tilt_deg": cam.tilt_deg, "pan_deg": cam.pan_deg, "roll_deg": cam.roll_deg,
            "focal_px": k.fx, "distance_mm": cam.distance_mm, "target_mm": list(cam.target_mm),
            "camera_rate_hz": c.camera_rate_hz, "latency_s": list(c.latency_s),
            "marker_side_mm": c.marker_side_mm, "base_mount_mm": list(c.base_mount.offset_mm),
            "ee_mount_mm": list(c.ee_mount.offset_mm), "pixel_noise_px": c.pixel_noise_px,
            "goal": {"u_px": self.goal.u, "v_px": self.goal.v, "heading_deg": math.degrees(self.goal.psi)},
            "goal_lengths_mm": None if self.goal_lengths_mm is None else [list(r) for r in self.goal_lengths_mm],
        }


#: The demo's goal (``make demo``'s ``GOAL``: the paper's S-shape on the right side), px and rad.
NOMINAL_GOAL = Pose(726.0, 450.0, math.radians(112.0))


def nominal_rig() -> Rig:
    """The demo's rig: the simulator as ``config/params.yaml`` configures ``arm_simulator`` (camera
    tilt 15°, σ 0.5 px, 100 ms latency, dead band 0.2 mm/s, tendon offsets ±20 % off), with the
    demo's goal."""
    sim = SimConfig(camera_pose=CameraPose(tilt_deg=15.0, distance_mm=650.0), pixel_noise_px=0.5,
                    drop_probability=0.0, latency_s=(0.1, 0.1), camera_rate_hz=30.0, dead_band_mm_s=0.2,
                    offset_error=(0.2, -0.2), actuator_gain_error=(0.0, 0.0), actuator_tau_s=0.08,
                    actuator_vmax_mm_s=12.0, marker_side_mm=30.0, seed=1)
    return Rig("nominal", sim, NOMINAL_GOAL)


def _uniform(rng: np.random.Generator, r: tuple[float, float], size=None):
    # uniform(a, a) is exactly a, so a zero-width range pins the quantity without shifting later draws.
    return rng.uniform(r[0], r[1], size)


def _mount(rng: np.random.Generator, ranges: FamilyRanges, along_mm: float) -> MarkerMount:
    centred = rng.random() < ranges.mount_centred_fraction
    across = float(_uniform(rng, ranges.mount_across_mm))
    return MarkerMount(offset_mm=(along_mm, 0.0 if centred else across))


def _draw_sim(rng: np.random.Generator, ranges: FamilyRanges, n_modules: int) -> SimConfig:
    base = SimConfig(n_modules=n_modules, offset_error=(0.0,) * n_modules,
                     actuator_gain_error=(0.0,) * n_modules)
    focal = float(_uniform(rng, ranges.focal_px))
    k0 = base.intrinsics
    intr = Intrinsics(width=k0.width, height=k0.height, fx=focal, fy=focal, cx=k0.cx, cy=k0.cy)
    along, across = float(_uniform(rng, ranges.target_along_mm)), float(_uniform(rng, ranges.target_across_mm))
    bp = Pose(base.base_xy_mm[0], base.base_xy_mm[1], base.base_heading_rad)
    target = bp.to_world((along, across))
    cam = CameraPose(target_mm=(float(target[0]), float(target[1])),
                     distance_mm=float(_uniform(rng, ranges.distance_mm)),
                     tilt_deg=float(_uniform(rng, ranges.tilt_deg)), pan_deg=float(_uniform(rng, ranges.pan_deg)),
                     roll_deg=float(_uniform(rng, ranges.roll_deg)))
    lat = np.sort(_uniform(rng, ranges.latency_s, 2))
    return dataclasses.replace(
        base,
        offset_error=tuple(float(x) for x in _uniform(rng, ranges.offset_error, n_modules)),
        actuator_gain_error=tuple(float(x) for x in _uniform(rng, ranges.actuator_gain_error, n_modules)),
        actuator_tau_s=float(_uniform(rng, ranges.actuator_tau_s)),
        dead_band_mm_s=float(_uniform(rng, ranges.dead_band_mm_s)),
        intrinsics=intr, camera_pose=cam,
        camera_rate_hz=float(_uniform(rng, ranges.camera_rate_hz)),
        latency_s=(float(lat[0]), float(lat[1])),
        marker_side_mm=float(_uniform(rng, ranges.marker_side_mm)),
        base_mount=_mount(rng, ranges, base.base_mount.offset_mm[0]),
        ee_mount=_mount(rng, ranges, base.ee_mount.offset_mm[0]),
        pixel_noise_px=float(_uniform(rng, ranges.pixel_noise_px)),
        seed=int(rng.integers(0, 2 ** 31 - 1)),
    )


def true_chain_mm(sim: SimConfig, lengths_mm):
    """The true arcs (world mm) for tendon lengths (n_modules, 2), with the rig's true offsets."""
    L = np.asarray(lengths_mm, dtype=float).reshape(-1, 2)
    d = sim.true_offsets_mm
    base = Pose(sim.base_xy_mm[0], sim.base_xy_mm[1], sim.base_heading_rad)
    return chain(base, [shape_from_lengths(L[i, 0], L[i, 1], d[i]) for i in range(L.shape[0])])


def image_pose(camera: PinholeCamera, pose_mm: Pose) -> Pose:
    """Image pose (px, heading of the imaged tangent) of a world pose on the plane."""
    p = camera.project(pose_mm.position[None, :])[0]
    d = camera.jacobian(pose_mm.position[None, :])[0] @ pose_mm.tangent
    return Pose(float(p[0]), float(p[1]), math.atan2(d[1], d[0]))


def marker_corners_px(sim: SimConfig, camera: PinholeCamera, lengths_mm) -> np.ndarray:
    """Image corners (8, 2) of the base and end-effector markers for true tendon lengths."""
    arcs = true_chain_mm(sim, lengths_mm)
    mb = sim.base_mount.marker_pose_world(arcs[0].base)
    me = sim.ee_mount.marker_pose_world(arcs[-1].tip())
    side = sim.marker_side_mm
    return camera.project(np.vstack([marker_corners(mb.position, mb.psi, side),
                                     marker_corners(me.position, me.psi, side)]))


def growth_paths(sim: SimConfig, goal_lengths_mm, steps: int = 8) -> list[np.ndarray]:
    """Tendon states (n_modules, 2) from the shrunk arm to ``goal_lengths_mm``, module after module,
    along two ways of growing: lengths moving linearly, and straight growth to the goal's arc
    length followed by bending (the visibility check of a goal walks both)."""
    goal = np.asarray(goal_lengths_mm, dtype=float).reshape(-1, 2)
    lo = sim.geometry.length_min_mm
    out = []
    state = np.full_like(goal, lo)
    for i in range(goal.shape[0]):
        s_goal = (goal[i, 0] + 2.0 * goal[i, 1]) / 3.0
        for f in np.linspace(0.0, 1.0, steps + 1):
            lin = state.copy()
            lin[i] = lo + f * (goal[i] - lo)
            out.append(lin)
            straight = state.copy()
            straight[i] = lo + f * (s_goal - lo)
            out.append(straight)
            bend = state.copy()
            bend[i] = s_goal + f * (goal[i] - s_goal)
            out.append(bend)
        state[i] = goal[i]
    return out


def markers_visible(sim: SimConfig, goal_lengths_mm, margin_px: float, camera: PinholeCamera | None = None) -> bool:
    """True when every marker corner stays ``margin_px`` inside the image on :func:`growth_paths`."""
    cam = camera or PinholeCamera(sim.intrinsics, sim.camera_pose)
    w, h = sim.intrinsics.width, sim.intrinsics.height
    for lengths in growth_paths(sim, goal_lengths_mm):
        try:
            c = marker_corners_px(sim, cam, lengths)
        except InvalidInputError:  # a point behind the camera is not visible
            return False
        if not (np.all(c[:, 0] >= margin_px - 0.5) and np.all(c[:, 0] <= w - 0.5 - margin_px)
                and np.all(c[:, 1] >= margin_px - 0.5) and np.all(c[:, 1] <= h - 0.5 - margin_px)):
            return False
    return True


def draw_rig(ranges: FamilyRanges, seed: int, index: int, n_modules: int = 2) -> Rig:
    """Rig ``index`` of the family drawn with ``seed`` (see the module docstring).

    Raises :class:`ConfigurationError` when ``rig_attempts`` rigs in a row had no goal that keeps
    the markers in the image (the ranges cannot frame the arm).
    """
    rng = np.random.default_rng([int(seed), int(index)])
    g = SimConfig().geometry
    lo, hi = g.length_min_mm + ranges.goal_inner_margin_mm, g.length_max_mm - ranges.goal_inner_margin_mm
    if lo > hi:
        raise ConfigurationError(f"goal_inner_margin_mm {ranges.goal_inner_margin_mm} leaves no tendon range")
    for attempt in range(ranges.rig_attempts):
        sim = _draw_sim(rng, ranges, n_modules)
        cam = PinholeCamera(sim.intrinsics, sim.camera_pose)
        for _ in range(ranges.goal_attempts):
            lengths = rng.uniform(lo, hi, (n_modules, 2))
            if not markers_visible(sim, lengths, ranges.image_margin_px, cam):
                continue
            goal = image_pose(cam, true_chain_mm(sim, lengths)[-1].tip())
            return Rig(f"family-{seed}-{index}", sim, goal, tuple(tuple(float(x) for x in r) for r in lengths), attempt)
    raise ConfigurationError(
        f"no rig of {ranges.rig_attempts} drawn (seed {seed}, index {index}) keeps both markers "
        f"{ranges.image_margin_px} px inside the image on the way to any goal: widen the camera "
        "distance or narrow the focal length range")

