"""Figures from topic streams (what a headless launch writes into its run folder)."""
import pytest

pytest.importorskip("matplotlib")

from origami_arm_vs.evaluation.plots import plot_streams  # noqa: E402


def test_one_png_per_module_seen(tmp_path):
    feats = [{"stamp": 1.0 + 0.1 * k, "active": k // 10, "s": 100.0 + k, "kappa": 0.001} for k in range(20)]
    refs = [{"stamp": 1.0 + 0.1 * k, "active": k // 10, "phase": 1, "s_ref": 100.0 + k, "kappa_ref": 0.001}
            for k in range(20)]
    paths = plot_streams(feats, refs, tmp_path)
    assert [p.name for p in paths] == ["features_module1.png", "features_module2.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)


def test_nothing_received_writes_nothing(tmp_path):
    assert plot_streams([], [], tmp_path) == []
