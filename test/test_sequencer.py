"""The grow-to-shape state machine: phases, switch timing, freeze signal, pause and reset."""
import numpy as np
import pytest

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.control.reference import ReferenceConfig
from origami_arm_vs.control.sequencer import GrowSequencer, Phase, SequencerConfig


def make():
    cfg = SequencerConfig(ReferenceConfig(speed_px_s=10.0, window=3), switch_settle_s=1.0)
    seq = GrowSequencer(cfg)
    seq.set_targets([(150.0, 0.002), (130.0, -0.003)])
    return seq


def test_full_sequence_with_freeze_and_next_module_start():
    seq = make()
    with pytest.raises(InvalidInputError):
        GrowSequencer().start(0.0, 100.0)
    seq.start(0.0, 100.0)
    assert seq.update(1.0, 0, (110.0, 0.002)).phase == Phase.GROWING
    st = seq.update(5.0, 0, (150.0, 0.002))
    assert st.phase == Phase.SETTLING and st.f_ref == pytest.approx([150.0, 0.002])
    seq.update(5.1, 0, (150.0, 0.002))
    st = seq.update(5.2, 0, (150.0, 0.002))
    assert st.phase == Phase.SWITCHING and st.stopped_at == 5.2 and np.all(st.fdot_ref == 0)
    assert not seq.update(5.9, 0, (150.0, 0.002)).froze
    st = seq.update(6.2, 0, (150.0, 0.002))  # features still of module 0: freeze, wait for module 1
    assert st.froze and st.active == 1 and st.phase == Phase.SWITCHING
    st = seq.update(6.3, 1, (95.0, 0.0))
    assert st.phase == Phase.GROWING and st.active == 1
    assert st.f_ref == pytest.approx([95.0, -0.003]) and st.fdot_ref == pytest.approx([10.0, 0.0])
    for k in range(3):
        st = seq.update(20.0 + 0.1 * k, 1, (130.0, -0.003))
    assert st.phase == Phase.HOLDING


def test_pause_stops_the_reference_and_resume_continues():
    seq = make()
    seq.start(0.0, 100.0)
    seq.update(1.0)
    seq.pause(1.0)
    st = seq.update(4.0)
    assert st.phase == Phase.PAUSED and st.f_ref[0] == pytest.approx(110.0) and np.all(st.fdot_ref == 0)
    seq.start(4.0, 0.0)  # start while paused = resume
    st = seq.update(5.0)
    assert st.phase == Phase.GROWING and st.f_ref[0] == pytest.approx(120.0)


def test_reset_keeps_the_plan_and_returns_to_idle():
    seq = make()
    seq.start(0.0, 100.0)
    seq.reset()
    assert seq.phase == Phase.IDLE and seq.active == -1 and len(seq.targets) == 2
    assert seq.update(1.0).phase == Phase.IDLE
    seq.start(0.0, 100.0)
    with pytest.raises(InvalidInputError):
        seq.start(1.0, 100.0)


def test_features_of_another_module_do_not_count():
    seq = make()
    seq.start(0.0, 150.0)  # already at length
    for k in range(5):
        st = seq.update(1.0 + 0.1 * k, 1, (150.0, 0.002))
    assert st.phase == Phase.SETTLING


def test_shrinking_keeps_the_plan_and_holds_until_reset():
    from origami_arm_vs.control.sequencer import GrowSequencer, Phase

    seq = GrowSequencer()
    seq.set_targets([(150.0, 0.003), (180.0, -0.002)])
    seq.shrink(1)
    st = seq.update(1.0, 1, (120.0, 0.001))
    assert st.phase == Phase.SHRINKING and st.active == 1 and not st.f_ref.any() and not st.fdot_ref.any()
    seq.shrink(0)
    assert seq.update(2.0).active == 0
    seq.reset()
    assert seq.phase == Phase.IDLE and [tuple(x) for x in seq.targets] == [(150.0, 0.003), (180.0, -0.002)]
    assert Phase.of(6) == Phase.SHRINKING and Phase.of(42) == Phase.IDLE
