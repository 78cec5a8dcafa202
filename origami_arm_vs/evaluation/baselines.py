"""The controllers the benchmark compares, as settings of the same one-process loop.

Every variant runs the same plant, camera, calibration, IK, module sequencing (grow module 1,
settle, stop and measure, switch, grow module 2) and the same windowed switch rule; only the
part named differs, so a difference in the numbers is that part's doing:

* ``ours`` — the method of the paper: the growing reference (§III-E) at the configured arc-length
  speed, times the speed factor (§V-C: ×1, ×1.5, ×2), with the adaptive Jacobian (eqs. 5–6).
* ``frozen_jacobian`` — (a) the same servo and growing reference with the Jacobian frozen at its
  initial guess: no adaptation (``LoopConfig.freeze_jacobian``: the Broyden step ``eta`` is 0, so
  ``J`` stays ``J0`` — the guess is 50 % off in gain under the realistic settings).
* ``direct`` — (b) direct shape servoing to the final features, no growing reference: when a
  module is activated its reference stands at ``(s*, kappa*)`` at once
  (``ReferenceConfig.jump``), with no feed-forward; adaptive Jacobian as ours. This is what a user
  would do without this method (the authors' previous approach). Its motion does not depend on a
  growth speed, so it is run once per goal and its row is the same at every speed.
"""

from __future__ import annotations

from dataclasses import replace

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.sim.loop import LoopConfig

VARIANTS = ("ours", "frozen_jacobian", "direct")

LABELS = {
    "ours": "(c) ours: growing reference + adaptive J",
    "frozen_jacobian": "(a) frozen J (no adaptation)",
    "direct": "(b) direct shape servo (no growing reference)",
}

#: Variants whose behaviour does not depend on the growth speed of the reference.
SPEED_INDEPENDENT = frozenset({"direct"})


def variant_config(base: LoopConfig, variant: str, speed_factor: float = 1.0) -> LoopConfig:
    """``base`` (the controller settings of a scenario) turned into ``variant`` at
    ``speed_factor`` × the base growth speed."""
    if variant not in VARIANTS:
        raise ConfigurationError(f"unknown variant {variant!r}; known: {', '.join(VARIANTS)}")
    if not speed_factor > 0:
        raise ConfigurationError(f"speed factor must be > 0, got {speed_factor}")
    ref = replace(base.reference, speed_px_s=base.reference.speed_px_s * float(speed_factor))
    if variant == "ours":
        return replace(base, reference=ref, freeze_jacobian=False)
    if variant == "frozen_jacobian":
        return replace(base, reference=ref, freeze_jacobian=True)
    return replace(base, reference=replace(base.reference, jump=True), freeze_jacobian=False)
