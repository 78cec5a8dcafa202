"""diagnostics.Report: a change goes out at once (not faster than min_interval_s), else a heartbeat."""
from origami_arm_vs.diagnostics import OK, WARN, Report, Status


def test_first_status_change_and_heartbeat():
    r = Report(period_s=1.0, min_interval_s=0.05)
    assert r.set(Status(OK, "fine"), 0.0)
    r.mark_sent(0.0)
    assert not r.set(Status(OK, "fine"), 0.5)             # same status: only the heartbeat
    assert r.due(1.0)
    r.mark_sent(1.0)
    assert not r.set(Status(WARN, "lost"), 1.01)          # a change within min_interval_s waits ...
    assert r.due(1.06)                                    # ... and goes out right after
    assert r.mark_sent(1.06).level == WARN
