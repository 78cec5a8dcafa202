"""Scenarios: a YAML file → simulator settings, controller settings, goal(s) and obstacles.

A scenario file (see ``config/scenario_*.yaml``)::

    name: s_shape_right
    goal:                       # one of:
      u_px: 800                 #   a pixel pose as the click tool gives it ...
      v_px: 500
      heading_deg: 90           #   tip heading atan2(dv, du), degrees
      # shape: [[170, -0.7], [170, 1.2]]   ... or a physical shape to aim at: per module
      #                                      (arc length mm, central angle rad), projected
      # random: {count: 20, seed: 7}       ... or random reachable goals
    simulator: {...}            # any SimConfig field; camera: {tilt_deg, ...}; intrinsics: {...}
    controller: {...}           # any LoopConfig field; servo: {...}; reference: {...}
    obstacles:                  # optional, px
      - {circle: [u, v, r]}
      - {polygon: [[u, v], [u, v], [u, v]]}
    clearance_px: 10

Unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from dataclasses import dataclass, field

import numpy as np

from origami_arm_vs.model.arc import Pose, chain
from origami_arm_vs.sim.pinhole import CameraPose, Intrinsics
from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.obstacles import CircleObstacle, PolygonObstacle
from origami_arm_vs.sim.loop import LoopConfig
from origami_arm_vs.vision.marker import MarkerMount
from origami_arm_vs.control.reference import ReferenceConfig
from origami_arm_vs.control.servo import ServoConfig
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig
from origami_arm_vs.model.tendon import TendonGeometry, shape_from_lengths


@dataclass(frozen=True)
class Scenario:
    name: str
    sim: SimConfig
    loop: LoopConfig
    goals: tuple[Pose, ...]
    obstacles: tuple = ()
    clearance_px: float = 0.0
    description: str = ""
    source: dict = field(default_factory=dict, compare=False)


def _build(cls, data, where: str, nested: dict | None = None):
    """Dataclass ``cls`` from a mapping; nested dataclass fields via ``nested`` builders."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigurationError(f"{where} must be a mapping, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    nested = nested or {}
    unknown = sorted(set(data) - names - set(nested))
    if unknown:
        raise ConfigurationError(f"unknown key(s) in {where}: {unknown}; known: {sorted(names)}")
    kwargs = {}
    for k, v in data.items():
        if k in nested:
            kwargs[k] = nested[k](v, f"{where}.{k}")
        else:
            kwargs[k] = tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigurationError(f"{where}: {exc}") from None


def sim_config_from_dict(data: dict | None, where: str = "simulator") -> SimConfig:
    data = dict(data or {})
    renames = {"camera": "camera_pose"}
    for a, b in renames.items():
        if a in data:
            data[b] = data.pop(a)
    return _build(SimConfig, data, where, nested={
        "geometry": lambda d, w: _build(TendonGeometry, d, w),
        "camera_pose": lambda d, w: _build(CameraPose, d, w),
        "intrinsics": lambda d, w: _build(Intrinsics, d, w),
        "base_mount": lambda d, w: _build(MarkerMount, d, w),
        "ee_mount": lambda d, w: _build(MarkerMount, d, w),
    })


def loop_config_from_dict(data: dict | None, where: str = "controller") -> LoopConfig:
    return _build(LoopConfig, data, where, nested={
        "servo": lambda d, w: _build(ServoConfig, d, w),
        "reference": lambda d, w: _build(ReferenceConfig, d, w),
    })


def goal_from_shape(sim: ArmSimulator, shape) -> Pose:
    """Image goal pose of the EE backbone point for a physical shape [(s_mm, theta_rad), ...]."""
    sc = sim.config
    shape = [(float(s), float(th) / float(s)) for s, th in shape]
    if len(shape) != sc.n_modules:
        raise ConfigurationError(f"goal shape needs {sc.n_modules} modules, got {len(shape)}")
    base = Pose(sc.base_xy_mm[0], sc.base_xy_mm[1], sc.base_heading_rad)
    tip = chain(base, shape)[-1].tip()
    p = sim.project(np.array([tip.position, tip.position + 2.0 * tip.tangent]))
    d = p[1] - p[0]
    return Pose(float(p[0, 0]), float(p[0, 1]), math.atan2(d[1], d[0]))


def random_reachable_goals(sim_config: SimConfig, count: int, seed: int,
                           inner_margin_mm: float = 12.0, image_margin_px: float = 40.0) -> list[Pose]:
    """Goals the *true* arm can reach: random tendon lengths (kept ``inner_margin_mm`` inside the
    limits), the resulting tip pose projected into the image; goals off the image are redrawn."""
    if count < 0:
        raise ConfigurationError(f"goal count must be >= 0, got {count}")
    rng = np.random.default_rng(seed)
    sim = ArmSimulator(sim_config)
    g = sim_config.geometry
    d_true = sim_config.true_offsets_mm
    lo, hi = g.length_min_mm + inner_margin_mm, g.length_max_mm - inner_margin_mm
    w, h = sim_config.intrinsics.width, sim_config.intrinsics.height
    goals = []
    for _ in range(100 * max(count, 1)):
        if len(goals) == count:
            break
        lengths = rng.uniform(lo, hi, (sim_config.n_modules, 2))
        shape = []
        for m in range(sim_config.n_modules):
            s, k = shape_from_lengths(lengths[m, 0], lengths[m, 1], d_true[m])
            shape.append((s, k * s))
        goal = goal_from_shape(sim, shape)
        if image_margin_px <= goal.u <= w - image_margin_px and image_margin_px <= goal.v <= h - image_margin_px:
            goals.append(goal)
    if len(goals) < count:
        raise ConfigurationError("could not draw enough goals inside the image; check the camera settings")
    return goals


def _obstacles(data) -> tuple:
    out = []
    for k, ob in enumerate(data or []):
        if not isinstance(ob, dict) or len(ob) != 1:
            raise ConfigurationError(f"obstacle {k} must be {{circle: [u, v, r]}} or {{polygon: [[u, v], ...]}}")
        (kind, val), = ob.items()
        if kind == "circle":
            if len(val) != 3:
                raise ConfigurationError(f"obstacle {k}: circle needs [u, v, r]")
            out.append(CircleObstacle((float(val[0]), float(val[1])), float(val[2])))
        elif kind == "polygon":
            out.append(PolygonObstacle(tuple((float(u), float(v)) for u, v in val)))
        else:
            raise ConfigurationError(f"obstacle {k}: unknown kind {kind!r}")
    return tuple(out)


def scenario_from_dict(data: dict, name: str = "scenario") -> Scenario:
    if not isinstance(data, dict):
        raise ConfigurationError("a scenario file must hold a mapping at the top level")
    known = {"name", "description", "goal", "simulator", "controller", "obstacles", "clearance_px"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigurationError(f"unknown top-level key(s) in scenario: {unknown}; known: {sorted(known)}")
    sim_cfg = sim_config_from_dict(data.get("simulator"))
    loop_cfg = loop_config_from_dict(data.get("controller"))
    goal = data.get("goal")
    if not isinstance(goal, dict):
        raise ConfigurationError("scenario needs a goal: {u_px, v_px, heading_deg}, {shape: ...} or {random: ...}")
    if "random" in goal:
        r = goal["random"] or {}
        goals = random_reachable_goals(sim_cfg, int(r.get("count", 20)), int(r.get("seed", 0)),
                                       float(r.get("inner_margin_mm", 12.0)))
    elif "shape" in goal:
        goals = [goal_from_shape(ArmSimulator(sim_cfg), goal["shape"])]
    elif {"u_px", "v_px", "heading_deg"} <= set(goal):
        try:
            goals = [Pose(float(goal["u_px"]), float(goal["v_px"]), math.radians(float(goal["heading_deg"])))]
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"goal: {exc}") from None
    else:
        raise ConfigurationError(f"goal must give u_px, v_px, heading_deg, or shape, or random; got {sorted(goal)}")
    return Scenario(name=str(data.get("name", name)), sim=sim_cfg, loop=loop_cfg, goals=tuple(goals),
                    obstacles=_obstacles(data.get("obstacles")),
                    clearance_px=float(data.get("clearance_px", 0.0)),
                    description=str(data.get("description", "")), source=data)


def load_scenario(path) -> Scenario:
    import yaml

    path = pathlib.Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigurationError(f"scenario file {path} does not exist") from None
    except yaml.YAMLError as exc:
        raise ConfigurationError(f"scenario file {path} is not valid YAML: {exc}") from None
    return scenario_from_dict(data, name=path.stem)
