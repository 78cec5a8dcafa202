"""Tip-offset calibration file: written, reloaded after a restart, refused when missing or wrong."""
import pytest

from origami_arm_vs.vision.tip_offset import load_tip_offsets, save_tip_offsets
from origami_arm_vs.errors import CalibrationError
from origami_arm_vs.vision.shape import TipOffset


def test_written_and_reloaded(tmp_path):
    path = save_tip_offsets(tmp_path / "sub" / "tip.yaml", [TipOffset(0, (-99.9, -0.4))], 30.0)
    assert path.read_text().startswith("# origami_arm_vs tip-offset calibration")
    (off,) = load_tip_offsets(path, 30.0)
    assert off.module == 0 and off.offset_mm == pytest.approx((-99.9, -0.4))
    assert not list(path.parent.glob("*.tmp"))


@pytest.mark.parametrize("text, match", [
    (None, "no tip-offset calibration"),
    ("format: 2\n", "not a format-1"),
    ("format: 1\ntip_offsets: []\nmarker_side_mm: 30.0\n", "holds no tip offsets"),
    ("format: 1\ntip_offsets: [{module: 1, x_mm: nan, y_mm: 0}]\nmarker_side_mm: 30.0\n", "malformed"),
    ("format: 1\ntip_offsets: [{module: 0, x_mm: 1, y_mm: 0}]\nmarker_side_mm: 30.0\n", "malformed"),
    ("format: [unclosed\n", "unreadable"),
])
def test_refused_with_an_actionable_message(tmp_path, text, match):
    path = tmp_path / "tip.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(CalibrationError, match=match) as exc:
        load_tip_offsets(path, 30.0)
    assert "click module 1's tip again" in str(exc.value)


def test_other_marker_size_is_refused(tmp_path):
    path = save_tip_offsets(tmp_path / "tip.yaml", [TipOffset(0, (-100.0, 0.0))], 30.0)
    with pytest.raises(CalibrationError, match="40.0 mm"):
        load_tip_offsets(path, 40.0)
