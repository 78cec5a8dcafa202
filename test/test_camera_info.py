"""camera_info.py: camera_info_manager YAML files, the uncalibrated default, the simulator's exact info."""
import numpy as np
import pytest
import yaml

from origami_arm_vs.sim.pinhole import CameraPose, Intrinsics, PinholeCamera
from origami_arm_vs.vision.camera_info import (from_intrinsics, load_camera_info, parse_camera_info, resolve_url,
                                        uncalibrated)
from origami_arm_vs.errors import CalibrationError, ConfigurationError

# As camera_calibration writes it (ost.yaml), for a D435i colour stream at 1280x720.
OST = """\
image_width: 1280
image_height: 720
camera_name: d435i_color
camera_matrix:
  rows: 3
  cols: 3
  data: [912.5, 0.0, 641.2, 0.0, 911.8, 362.4, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.11, -0.23, 0.001, -0.002, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [915.0, 0.0, 640.0, 0.0, 0.0, 914.0, 361.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def test_file_url_path_and_fields(tmp_path):
    f = tmp_path / "ost.yaml"
    f.write_text(OST)
    for url in (f"file://{f}", str(f)):
        info = load_camera_info(url)
        assert (info.width, info.height, info.camera_name) == (1280, 720, "d435i_color")
        assert info.k[0] == 912.5 and info.k[5] == 362.4 and info.d == (0.11, -0.23, 0.001, -0.002, 0.0)
        assert info.p[0] == 915.0 and len(info.p) == 12 and info.calibrated


def test_empty_url_is_uncalibrated():
    info = load_camera_info("", 640, 480, "cam")
    assert info == uncalibrated(640, 480, "cam")
    assert not info.calibrated and info.k == (0.0,) * 9 and (info.width, info.height) == (640, 480)


def test_missing_fields_default_like_camera_info_manager(tmp_path):
    doc = yaml.safe_load(OST)
    for key in ("rectification_matrix", "projection_matrix", "distortion_coefficients"):
        del doc[key]
    info = parse_camera_info(doc)
    assert info.r == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) and info.d == ()
    assert info.p == (912.5, 0.0, 641.2, 0.0, 0.0, 911.8, 362.4, 0.0, 0.0, 0.0, 1.0, 0.0)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.pop("image_width"), "image_width"),
    (lambda d: d.update(image_height=-5), "positive"),
    (lambda d: d.update(distortion_model="fisheye2"), "distortion_model"),
    (lambda d: d["camera_matrix"].update(data=[1.0] * 8), "3x3"),
    (lambda d: d["camera_matrix"].update(data=[0.0] * 9), "fx, fy > 0"),
    (lambda d: d["projection_matrix"].update(data=["a"] * 12), "numbers"),
    (lambda d: d["camera_matrix"].update(data=[float("nan")] * 9), "non-finite"),
    (lambda d: d["distortion_coefficients"].update(cols=4), "1x4"),
    (lambda d: d.update(camera_matrix=[1, 2, 3]), "mapping"),
])
def test_malformed_files_name_the_field(edit, match):
    doc = yaml.safe_load(OST)
    edit(doc)
    with pytest.raises(CalibrationError, match=match):
        parse_camera_info(doc, "ost.yaml")


def test_unreadable_and_missing(tmp_path):
    with pytest.raises(CalibrationError, match="does not exist"):
        load_camera_info(f"file://{tmp_path}/none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera_matrix: [unclosed")
    with pytest.raises(CalibrationError, match="cannot be read"):
        load_camera_info(str(bad))
    with pytest.raises(CalibrationError, match="YAML mapping"):
        parse_camera_info([1, 2])


def test_urls():
    assert resolve_url("") is None and resolve_url("   ") is None
    assert resolve_url("file:///a/b%20c.yaml") == "/a/b c.yaml"
    with pytest.raises(ConfigurationError, match="only local"):
        resolve_url("file://otherhost/a.yaml")
    with pytest.raises(ConfigurationError, match="unsupported scheme"):
        resolve_url("http://127.0.0.1/a.yaml")
    with pytest.raises(ConfigurationError):
        resolve_url(5)


def test_simulator_info_projects_like_the_camera():
    k = Intrinsics(fx=900.0, fy=910.0, cx=630.0, cy=350.0)
    info = from_intrinsics(k)
    cam = PinholeCamera(k, CameraPose(tilt_deg=12.0))
    pts = np.array([[0.0, 0.0, 0.0], [50.0, 120.0, 0.0], [-80.0, 200.0, 0.0]])
    # Camera-frame points through the published P must land where the simulator's camera puts them.
    pc = (cam.R @ pts.T).T + cam.t
    P = np.asarray(info.p).reshape(3, 4)
    uvw = (P @ np.c_[pc, np.ones(len(pc))].T).T
    assert np.allclose(uvw[:, :2] / uvw[:, 2:], cam.project(pts), atol=1e-9)
    assert info.calibrated and (info.width, info.height) == (k.width, k.height)
