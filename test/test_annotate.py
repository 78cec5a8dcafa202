"""The overlay drawing: each element lands where its message says, in its colour; nothing is drawn
in place of an empty overlay; garbage geometry does not crash the drawing."""
import math

import numpy as np
import pytest

from origami_arm_vs.tool.annotate import (DESIRED_COLOUR, MARKER_COLOUR, MODULE_COLOURS, PREVIEW_BAD_COLOUR,
                                     REFERENCE_COLOUR, Overlay, draw, status_line)
from origami_arm_vs.model.arc import Arc, Pose

W, H = 640, 480


def blank():
    return np.full((H, W, 3), 30, np.uint8)


def arcs_msg(active=1):
    # Module 1 straight down from (320, 40) for 150 px, module 2 straight right from (320, 190) for 120 px.
    return {"stamp": 0.0, "n_modules": 2, "active": active, "base_u": (320.0, 320.0), "base_v": (40.0, 190.0),
            "base_psi": (math.pi / 2, 0.0), "s": (150.0, 120.0), "kappa": (0.0, 0.0), "frozen": (1, 0)}


def near(img, u, v, colour, r=3, tol=40):
    patch = img[int(v) - r:int(v) + r + 1, int(u) - r:int(u) + r + 1].reshape(-1, 3).astype(int)
    return bool(np.any(np.all(np.abs(patch - np.array(colour)) < tol, axis=1)))


def test_empty_overlay_is_a_plain_copy():
    img = blank()
    out = draw(img, Overlay())
    assert out is not img and np.array_equal(out, img)


def test_fitted_arcs_one_colour_per_module():
    out = draw(blank(), Overlay(arcs=arcs_msg()))
    assert near(out, 320, 110, MODULE_COLOURS[0])        # on module 1
    assert near(out, 380, 190, MODULE_COLOURS[1])        # on module 2
    assert not near(out, 320, 110, MODULE_COLOURS[1])
    assert not near(out, 500, 400, MODULE_COLOURS[0]) and not near(out, 500, 400, MODULE_COLOURS[1])
    # The active module (2) is drawn thicker than the frozen one.
    col2 = np.all(np.abs(out[:, 380].astype(int) - MODULE_COLOURS[1]) < 40, axis=1).sum()
    row1 = np.all(np.abs(out[110].astype(int) - MODULE_COLOURS[0]) < 40, axis=1).sum()
    assert col2 > row1


def test_three_modules_three_colours():
    # Module 3 straight up from (440, 190) for 100 px, after the two of arcs_msg.
    three = {**arcs_msg(active=2), "n_modules": 3, "base_u": (320.0, 320.0, 440.0), "base_v": (40.0, 190.0, 190.0),
             "base_psi": (math.pi / 2, 0.0, -math.pi / 2), "s": (150.0, 120.0, 100.0), "kappa": (0.0, 0.0, 0.0),
             "frozen": (1, 1, 0)}
    out = draw(blank(), Overlay(arcs=three))
    assert len(set(MODULE_COLOURS[:3])) == 3
    for k, (u, v) in enumerate([(320, 110), (380, 190), (440, 140)]):
        assert near(out, u, v, MODULE_COLOURS[k], tol=25), k
        assert not any(near(out, u, v, MODULE_COLOURS[j], tol=25) for j in range(3) if j != k), k


def test_desired_shape_reference_markers_and_preview():
    desired = {"n_modules": 1, "goal_u": 500.0, "goal_v": 300.0, "goal_psi": 0.0, "base_u": (100.0,),
               "base_v": (300.0,), "base_psi": (0.0,), "s_star": (400.0,), "kappa_star": (0.0,)}
    ref = {"active": 1, "s_ref": 60.0, "kappa_ref": 0.0, "phase": 1}
    corners = (100.0, 400.0, 130.0, 400.0, 130.0, 430.0, 100.0, 430.0)
    markers = {"base_detected": 1, "ee_detected": 0, "base_corners": corners, "ee_corners": (0.0,) * 8}
    preview = (Arc(Pose(50.0, 50.0, 0.0), 100.0, 0.0),)
    out = draw(blank(), Overlay(arcs=arcs_msg(), desired=desired, reference=ref, markers=markers,
                                preview=preview, preview_goal=(150.0, 50.0, 0.0), preview_ok=False))
    assert near(out, 250, 300, DESIRED_COLOUR)
    assert near(out, 350, 190, REFERENCE_COLOUR)         # the first 60 px of module 2's reference
    assert not near(out, 430, 190, REFERENCE_COLOUR)     # ... and not beyond s_ref
    assert near(out, 115, 400, MARKER_COLOUR)
    assert near(out, 100, 50, PREVIEW_BAD_COLOUR)


def test_status_line_names_the_active_module_and_the_errors():
    ov = Overlay(reference={"active": 1, "phase": 2, "s_ref": 1.0, "kappa_ref": 0.0},
                 state={"error_s": -1.25, "error_kappa": 3e-5})
    text = status_line(ov)
    assert "module 2 active, settling" in text and "-1.2 px" in text and "3.00e-05" in text
    out = draw(blank(), ov)
    assert out[:34].max() == 255                           # white text on the black bar


def test_garbage_geometry_does_not_crash():
    bad = arcs_msg()
    bad.update(base_u=(1e12, math.nan), s=(-5.0, 1e9), kappa=(1e6, 0.0))
    out = draw(blank(), Overlay(arcs=bad, preview_goal=(math.inf, 0.0, 0.0)))
    assert out.shape == (H, W, 3)
    with pytest.raises(TypeError):
        draw(np.zeros((4, 4), np.uint8), Overlay())
