"""The reference tool's tip click until arc_fitter answers (origami_arm_vs.tool.tip_ack), without ROS:
when the click is sent again, which answer settles it, and what the page then says."""
import threading

import pytest

from origami_arm_vs.tool.tip_ack import NO_ANSWER, SUPERSEDED, PendingTipClick, TipAnswer, message

STAMP = (1_700_000_000, 123_456_789)
OK = TipAnswer(True, "none", 0, (-99.94, -0.41), True)


def sends_until_settled(p: PendingTipClick, t_end: float, dt: float = 0.1) -> list[float]:
    """Tick ``p`` every ``dt`` s from 0 to ``t_end``; the times a re-send was due."""
    out = []
    for k in range(int(round(t_end / dt)) + 1):
        t = round(k * dt, 6)
        if p.due(t):
            out.append(t)
    return out


def test_unanswered_click_is_sent_again_bounded_then_settles_with_no_answer():
    p = PendingTipClick(STAMP, 0.0, 0.5, 6)
    assert p.longest_wait_s == pytest.approx(3.5)
    times = sends_until_settled(p, 10.0)
    assert times == pytest.approx([0.5, 1.0, 1.5, 2.0, 2.5, 3.0])  # 6 re-sends after the first
    assert p.sends == 7 and p.settled and p.answer_ is None
    assert p.message() == NO_ANSWER == "no answer from arc_fitter: is it running?"
    assert not p.due(20.0), "settled: never sent again"


def test_answer_for_this_click_settles_it_and_stops_the_re_sends():
    p = PendingTipClick(STAMP, 0.0, 0.5, 6)
    assert p.due(0.5)
    assert not p.answer((STAMP[0], STAMP[1] + 1), OK), "another click's answer (1 ns apart) is not this one's"
    assert not p.settled
    assert p.answer(STAMP, OK)
    assert p.settled and p.answer_ == OK
    assert not p.answer(STAMP, TipAnswer(False, "already_grown", 0, (0.0, 0.0), False)), "the first answer counts"
    assert sends_until_settled(p, 5.0) == []
    assert p.message() == ("tip offset set: -99.9, -0.4 mm (end-effector marker frame; saved) — module 1's tip set; "
                           "all tips set")
    assert p.all_set


def test_refusals_in_words():
    for reason, words in [("no_ee_marker", "has not seen the end-effector marker"),
                          ("already_grown", "module 1 has already grown"),
                          ("invalid_click", "could not use the click"),
                          ("some_new_reason", "some new reason")]:
        text = message(TipAnswer(False, reason, 0, (0.0, 0.0), False))
        assert text.startswith("tip click refused: ") and words in text, text
    assert "not saved to a file)" in message(TipAnswer(True, "none", 0, (1.0, 2.0), False))


@pytest.mark.parametrize("module, n_modules, after, all_set", [
    (0, 2, "module 1's tip set; all tips set", True),
    (0, 3, "module 1's tip set; now click module 2's tip", False),
    (1, 3, "module 2's tip set; all 2 tips set", True),
    (2, 5, "module 3's tip set; now click module 4's tip", False),
    (3, 5, "module 4's tip set; all 4 tips set", True),
])
def test_an_accepted_click_says_which_tip_comes_next(module, n_modules, after, all_set):
    p = PendingTipClick(STAMP, 0.0, 0.5, 6, n_modules)
    assert not p.all_set, "not answered yet"
    assert p.answer(STAMP, TipAnswer(True, "none", module, (1.0, 2.0), True))
    assert p.message() == f"tip offset set: 1.0, 2.0 mm (end-effector marker frame; saved) — {after}"
    assert p.all_set is all_set
    refused = PendingTipClick(STAMP, 0.0, 0.5, 6, n_modules)
    refused.answer(STAMP, TipAnswer(False, "invalid_click", module, (0.0, 0.0), False))
    assert not refused.all_set, "a refusal keeps the page in tip mode"


def test_a_newer_click_supersedes_and_a_late_waiter_expires():
    p = PendingTipClick(STAMP, 0.0, 0.5, 6)
    p.supersede()
    assert p.settled and p.message() == SUPERSEDED and not p.due(1.0)
    q = PendingTipClick(STAMP, 0.0, 0.5, 6)
    q.expire()
    assert q.settled and q.message() == NO_ANSWER
    with pytest.raises(ValueError):
        PendingTipClick(STAMP, 0.0, 0.0, 6)


def test_wait_returns_when_another_thread_answers():
    p = PendingTipClick(STAMP, 0.0, 0.5, 6)
    assert not p.wait(0.01)
    t = threading.Timer(0.05, p.answer, (STAMP, OK))
    t.start()
    try:
        assert p.wait(5.0) and p.answer_ == OK
    finally:
        t.join()


def test_late_timer_ticks_keep_the_cadence_and_never_burst():
    p = PendingTipClick(STAMP, 0.0, 0.5, 6)
    assert p.due(0.58)            # 80 ms late
    assert not p.due(0.99)
    assert p.due(1.0)             # still at 1.0, not 1.08: lateness does not add up
    assert p.due(2.7)             # a 1.2 s stall: one send ...
    assert not p.due(2.8)         # ... not a burst to catch up
    assert p.due(3.2)
    assert p.wait_bound_s > p.longest_wait_s
