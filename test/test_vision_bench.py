"""The vision bench (origami_arm_vs/evaluation/vision_bench.py) and how bench.py reports it: every
stage timed on every frame, full frame and window side by side, the resolution table's sizes."""
import numpy as np

import cv2  # noqa: F401 (the bench runs real OpenCV detection)

from origami_arm_vs.evaluation import bench, vision_bench


def test_every_stage_is_timed_on_every_frame():
    res = vision_bench.measure(frames=4)
    assert set(res) == set(vision_bench.STAGES)
    assert all(v.shape == (4,) and np.all(v > 0) for v in res.values())
    # the tracker's callback contains its detection
    assert np.all(res["track"] >= res["detect"]) and np.all(res["track_window"] >= res["detect_window"])


def test_the_resolution_table_renders_the_sizes_it_names():
    table = vision_bench.resolution_table(frames=2, names=("720p", "1080p"))
    assert list(table) == ["720p", "1080p"] and table["1080p"]["size"] == [1920, 1080]
    for row in table.values():
        assert row["full"]["median"] > 0 and row["window"]["p90"] >= row["window"]["median"]
    sim = vision_bench._sim(15.0, (1920, 1080))
    small = vision_bench._sim(15.0, (1280, 720))
    # the same camera with more pixels: every projected point scales with the image
    p = np.array([[0.0, 100.0, 0.0]])
    assert np.allclose(sim.project(p), 1.5 * small.project(p))


def test_bench_reports_full_and_window_medians_at_720p():
    stages = bench.time_vision(3)
    assert set(stages) == set(bench.VISION_STAGES.values())
    ms = bench.aruco_720p_ms(stages)
    assert set(ms) == {"full", "window"} and all(isinstance(v, float) and v > 0 for v in ms.values())


def test_cli_refuses_bad_arguments(capsys):
    assert vision_bench.main(["--frames", "0"]) == 2
    assert vision_bench.main(["--resolutions", "8k"]) == 2
    assert "8k" in capsys.readouterr().err
