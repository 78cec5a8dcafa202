"""sim/faults.py: what each injected camera fault does to the frames, over exactly its window."""
import numpy as np
import pytest

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.sim import faults
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig


def frames(n=30, noise=0.5):
    sim = ArmSimulator(SimConfig(pixel_noise_px=noise, seed=3))
    out = []
    while len(out) < n:
        sim.step(np.array([1.0, 0.5, 0.0, 0.0]), 0.01)
        out += sim.poll_frames()
    return out[:n]


def test_no_fault_passes_frames_unchanged():
    cf = faults.CameraFaults()
    for f in frames(10):
        assert cf.apply(f) is f


@pytest.mark.parametrize("kind, field", [(faults.OCCLUDE_EE, "ee"), (faults.OCCLUDE_BASE, "base")])
def test_occlusion_hides_one_marker_over_its_window_only(kind, field):
    fs = frames()
    start, dur = fs[10].stamp, fs[20].stamp - fs[10].stamp
    cf = faults.CameraFaults()
    cf.add(faults.Fault(kind, start, dur))
    out = [cf.apply(f) for f in fs]
    hidden = [i for i, f in enumerate(out) if getattr(f, field) is None]
    assert hidden == list(range(10, 20))
    other = "base" if field == "ee" else "ee"
    assert all(getattr(f, other) is not None for f in out)


def test_dropped_frames_are_not_delivered():
    fs = frames()
    cf = faults.CameraFaults()
    cf.add(faults.Fault(faults.DROP_FRAMES, fs[5].stamp, fs[8].stamp - fs[5].stamp))
    out = [cf.apply(f) for f in fs]
    assert [i for i, f in enumerate(out) if f is None] == [5, 6, 7]


def test_a_frozen_camera_repeats_the_last_frame_with_new_stamps():
    fs = frames()
    cf = faults.CameraFaults()
    cf.add(faults.Fault(faults.FREEZE_CAMERA, fs[10].stamp, fs[15].stamp - fs[10].stamp))
    out = [cf.apply(f) for f in fs]
    for i in range(10, 15):
        assert out[i].stamp == fs[i].stamp
        np.testing.assert_array_equal(out[i].ee_corners_px, fs[9].ee_corners_px)
        np.testing.assert_array_equal(out[i].base_corners_px, fs[9].base_corners_px)
    assert not np.array_equal(out[15].ee_corners_px, fs[9].ee_corners_px)   # live again


def test_a_stamp_jump_offsets_the_stamps_of_its_window():
    fs = frames()
    cf = faults.CameraFaults()
    cf.add(faults.Fault(faults.STAMP_JUMP, fs[3].stamp, fs[6].stamp - fs[3].stamp, value=-12.5))
    out = [cf.apply(f) for f in fs]
    assert [round(o.stamp - f.stamp, 6) for o, f in zip(out, fs)][:8] == [0, 0, 0, -12.5, -12.5, -12.5, 0, 0]


@pytest.mark.parametrize("kwargs", [dict(kind=9, start_s=0.0, duration_s=1.0),
                                    dict(kind=faults.OCCLUDE_EE, start_s=0.0, duration_s=0.0),
                                    dict(kind=faults.OCCLUDE_EE, start_s=0.0, duration_s=61.0),
                                    dict(kind=faults.OCCLUDE_EE, start_s=float("nan"), duration_s=1.0),
                                    dict(kind=faults.OCCLUDE_EE, start_s=0.0, duration_s=1.0, value=2.0),
                                    dict(kind=faults.STAMP_JUMP, start_s=0.0, duration_s=1.0, value=0.0),
                                    dict(kind=faults.STAMP_JUMP, start_s=0.0, duration_s=1.0, value=7200.0)])
def test_a_bad_fault_is_refused_with_a_reason(kwargs):
    with pytest.raises(InvalidInputError):
        faults.Fault(**kwargs)
