"""The click gesture core: display → image mapping at any element size, drag → heading, validation,
rqt click pairs."""
import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.tool.gesture import ClickPair, ImageView, check_inside, goal_from_drag, heading, yaw_quaternion

sizes = st.floats(50, 4000)
unit = st.floats(0.0, 0.999)


@given(sizes, sizes, unit, unit)
def test_display_to_image_round_trip_any_element_size(dw, dh, fu, fv):
    view = ImageView(1280, 720, dw, dh)
    u, v = 1280 * fu, 720 * fv
    x, y = view.to_display(u, v)
    got = view.to_image(x, y)
    assert math.isclose(got[0], u, abs_tol=1e-6) and math.isclose(got[1], v, abs_tol=1e-6)


def test_contained_image_is_centred_with_its_aspect_kept():
    wide = ImageView(1280, 720, 1600, 720)      # letterboxed left and right
    assert wide.scale == 1.0 and wide.offset == (160.0, 0.0)
    assert wide.to_image(160.0, 0.0) == (0.0, 0.0)
    tall = ImageView(1280, 720, 640, 720)       # half size, bands above and below
    assert tall.scale == 0.5 and tall.offset == (0.0, 180.0)
    assert tall.to_image(320.0, 360.0) == (640.0, 360.0)
    with pytest.raises(InvalidInputError, match="outside"):
        wide.to_image(100.0, 10.0)              # on the band, not on the image


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "x", None, True])
def test_non_finite_or_non_numeric_input_is_refused(bad):
    view = ImageView(1280, 720, 640, 360)
    with pytest.raises(InvalidInputError):
        view.to_image(bad, 10.0)
    with pytest.raises(InvalidInputError):
        ImageView(1280, 720, bad, 360)


def test_points_outside_the_image_are_refused():
    for u, v in ((-0.1, 5), (1280, 5), (5, 720), (5, -1)):
        with pytest.raises(InvalidInputError, match="outside"):
            check_inside(u, v, 1280, 720)
    assert check_inside(1279.9, 719.9, 1280, 720) == (1279.9, 719.9)


@given(st.floats(-math.pi + 1e-6, math.pi), st.floats(5, 300), sizes, sizes)
def test_drag_heading_matches_the_gesture(psi, length_css, dw, dh):
    view = ImageView(1280, 720, dw, dh)
    u, v = 640.0, 360.0
    x0, y0 = view.to_display(u, v)
    x1, y1 = x0 + length_css * math.cos(psi), y0 + length_css * math.sin(psi)
    assume(length_css / view.scale >= 3.5)
    gu, gv, gpsi = goal_from_drag(view, x0, y0, x1, y1)
    assert math.isclose(gu, u, abs_tol=1e-6) and math.isclose(gv, v, abs_tol=1e-6)
    assert abs(math.atan2(math.sin(gpsi - psi), math.cos(gpsi - psi))) < 1e-9


def test_drag_may_end_outside_the_image_but_must_be_long_enough():
    view = ImageView(1280, 720, 1280, 720)
    assert goal_from_drag(view, 1270, 10, 1400, 10)[2] == 0.0
    with pytest.raises(InvalidInputError, match="too short"):
        goal_from_drag(view, 100, 100, 101, 101)
    assert heading(0, 0, 0, 10) == pytest.approx(math.pi / 2)  # v down: +90° points down the image


def test_yaw_quaternion_round_trip():
    for psi in (-3.0, -1.0, 0.0, 0.5, 3.1):
        x, y, z, w = yaw_quaternion(psi)
        assert x == y == 0.0 and math.isclose(2 * math.atan2(z, w), psi)
    with pytest.raises(InvalidInputError):
        yaw_quaternion(math.nan)


def test_rqt_click_pair():
    pair = ClickPair(1280, 720)
    assert pair.click(100, 200) is None and pair.first == (100.0, 200.0)
    u, v, psi = pair.click(100, 300)
    assert (u, v) == (100.0, 200.0) and psi == pytest.approx(math.pi / 2)
    assert pair.first is None
    with pytest.raises(InvalidInputError):
        pair.click(2000, 10)                   # outside: nothing kept
    assert pair.first is None
    pair.click(10, 10)
    with pytest.raises(InvalidInputError, match="too short"):
        pair.click(11, 10)                     # no direction: starts over
    assert pair.first is None
    with pytest.raises(InvalidInputError):
        pair.click(math.nan, 3)
