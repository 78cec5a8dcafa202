"""sensor_msgs/Image <-> numpy without cv_bridge (origami_arm_vs.vision.image)."""
import array

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.vision.image import ENCODINGS, ImageFields, from_array, to_array, to_bgr

try:
    import cv2
except ImportError:  # cv2 is optional; the numpy path is always tested
    cv2 = None

YUV = ("yuv422", "yuv422_yuy2")
SHAPES = {"bgr8": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4, "mono8": None, "mono16": None,
          "yuv422": 2, "yuv422_yuy2": 2}


def test_encodings_table():
    assert set(ENCODINGS) == set(SHAPES)
    for name, (channels, dtype, bpp) in ENCODINGS.items():
        assert channels * dtype.itemsize == bpp, name


@st.composite
def images(draw, encodings=tuple(SHAPES)):
    enc = draw(st.sampled_from(encodings))
    h = draw(st.integers(1, 9))
    w = draw(st.integers(1, 6)) * 2 if enc in YUV else draw(st.integers(1, 11))
    channels = SHAPES[enc]
    shape = (h, w) if channels is None else (h, w, channels)
    dtype = np.uint16 if enc == "mono16" else np.uint8
    a = draw(hnp.arrays(dtype, shape, elements=st.integers(0, np.iinfo(dtype).max)))
    return enc, a


@given(images(), st.integers(0, 7), st.booleans())
def test_round_trip_every_encoding_padded_rows_both_endiannesses(img, padding, big):
    enc, a = img
    f = from_array(a, enc, is_bigendian=big, step_padding=padding)
    bpp = ENCODINGS[enc][2]
    assert (f.height, f.width, f.encoding) == (a.shape[0], a.shape[1], enc)
    assert f.step == a.shape[1] * bpp + padding
    assert len(f.data) == f.step * f.height
    assert f.is_bigendian == int(big)
    back = to_array(f)
    assert back.shape == a.shape
    assert back.dtype.kind == "u" and back.dtype.itemsize == a.dtype.itemsize
    np.testing.assert_array_equal(back, a)
    # padding is written as zeros
    rows = np.frombuffer(f.data, np.uint8).reshape(f.height, f.step)
    assert not rows[:, f.step - padding:].any()
    # no copy, padded or not
    assert np.shares_memory(back, np.frombuffer(f.data, np.uint8))


def test_mono16_byte_order_on_the_wire():
    a = np.array([[0x1234, 0xABCD]], np.uint16)
    assert from_array(a, "mono16", is_bigendian=True).data == b"\x12\x34\xab\xcd"
    assert from_array(a, "mono16", is_bigendian=False).data == b"\x34\x12\xcd\xab"
    be = to_array(ImageFields(1, 2, "mono16", 1, 4, b"\x12\x34\xab\xcd"))
    le = to_array(ImageFields(1, 2, "mono16", 0, 4, b"\x34\x12\xcd\xab"))
    assert be.tolist() == le.tolist() == [[0x1234, 0xABCD]]
    assert be.dtype == np.dtype(">u2") and le.dtype == np.dtype("<u2")


def test_yuv_raw_byte_layout():
    f = ImageFields(1, 2, "yuv422", 0, 4, bytes([10, 20, 30, 40]))  # U Y0 V Y1
    assert to_array(f).tolist() == [[[10, 20], [30, 40]]]


@pytest.mark.parametrize("padding", [0, 5])
@pytest.mark.parametrize("kind", ["bytes", "bytearray", "array", "memoryview"])
def test_to_array_is_a_view_of_the_message_buffer(kind, padding):
    a = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    f = from_array(a, "bgr8", step_padding=padding)
    data = {"bytes": f.data, "bytearray": bytearray(f.data),
            "array": array.array("B", f.data), "memoryview": memoryview(f.data)}[kind]
    g = ImageFields(f.height, f.width, f.encoding, f.is_bigendian, f.step, data)
    v = to_array(g)
    assert np.shares_memory(v, np.frombuffer(data, np.uint8))
    assert v.strides == (f.step, 3, 1)
    np.testing.assert_array_equal(v, a)
    if kind == "bytearray":  # writable buffers give writable views: proof there is no copy
        v[0, 0, 0] = 99
        assert data[0] == 99


def test_longer_data_than_needed_is_accepted():
    f = ImageFields(1, 2, "mono8", 0, 2, b"\x01\x02\x03")
    assert to_array(f).tolist() == [[1, 2]]


@pytest.mark.parametrize("fields, match", [
    (ImageFields(2, 2, "bgr16", 0, 12, bytes(24)), "unsupported image encoding 'bgr16'"),
    (ImageFields(2, 2, "bgr8", 0, 6, bytes(11)), "truncated"),
    (ImageFields(2, 2, "bgr8", 0, 5, bytes(12)), "step 5 is smaller"),
    (ImageFields(2, 2, "mono16", 0, 3, bytes(8)), "step 3 is smaller"),
    (ImageFields(2, 3, "yuv422", 0, 6, bytes(12)), "width must be even"),
    (ImageFields(2, 3, "yuv422_yuy2", 0, 6, bytes(12)), "width must be even"),
    (ImageFields(-1, 2, "mono8", 0, 2, bytes(4)), "height must be >= 0"),
    (ImageFields(2, 2, "mono8", 0, 2, None), "bytes-like"),
])
def test_to_array_rejects(fields, match):
    with pytest.raises(InvalidInputError, match=match):
        to_array(fields)


@pytest.mark.parametrize("a, enc, match", [
    (np.zeros((2, 2, 3), np.uint8), "nv12", "unsupported"),
    (np.zeros((2, 2, 3), np.uint16), "bgr8", "needs a uint8 array"),
    (np.zeros((2, 2, 3), np.float32), "bgr8", "needs a uint8 array"),
    (np.zeros((2, 2), np.uint8), "mono16", "needs a uint16 array"),
    (np.zeros((2, 2, 4), np.uint8), "bgr8", r"shape \(h, w, 3\)"),
    (np.zeros((2, 2, 1), np.uint8), "mono8", r"shape \(h, w\)"),
    (np.zeros((2, 3, 2), np.uint8), "yuv422", "even width"),
])
def test_from_array_and_to_bgr_reject_mismatched_arrays(a, enc, match):
    with pytest.raises(InvalidInputError, match=match):
        from_array(a, enc)
    with pytest.raises(InvalidInputError, match=match):
        to_bgr(a, enc)


def test_from_array_rejects_negative_padding():
    with pytest.raises(InvalidInputError, match="step_padding"):
        from_array(np.zeros((1, 1), np.uint8), "mono8", step_padding=-1)


RED, GREEN, BLUE, WHITE = (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 255)


def test_to_bgr_rgb_family_by_hand():
    rgb = np.array([[RED, GREEN], [BLUE, WHITE]], np.uint8)
    want = [[[0, 0, 255], [0, 255, 0]], [[255, 0, 0], [255, 255, 255]]]
    assert to_bgr(rgb, "rgb8").tolist() == want
    alpha = np.full((2, 2, 1), 7, np.uint8)
    assert to_bgr(np.concatenate([rgb, alpha], axis=2), "rgba8").tolist() == want
    bgra = np.concatenate([rgb[..., ::-1], alpha], axis=2)
    assert to_bgr(bgra, "bgra8").tolist() == want
    out = to_bgr(rgb[..., ::-1], "bgr8")
    assert out.tolist() == want and out.flags.c_contiguous


def test_to_bgr_is_c_contiguous_uint8_for_every_encoding():
    for enc in SHAPES:
        channels = SHAPES[enc]
        shape = (2, 4) if channels is None else (2, 4, channels)
        dtype = np.uint16 if enc == "mono16" else np.uint8
        f = from_array(np.zeros(shape, dtype), enc, step_padding=3)
        out = to_bgr(to_array(f), enc)
        assert out.shape == (2, 4, 3) and out.dtype == np.uint8 and out.flags.c_contiguous, enc


def test_to_bgr_mono_by_hand():
    assert to_bgr(np.array([[0x1234]], np.uint16), "mono16").tolist() == [[[0x12] * 3]]
    be = to_array(ImageFields(1, 1, "mono16", 1, 2, b"\x12\x34"))
    assert to_bgr(be, "mono16").tolist() == [[[0x12] * 3]]
    assert to_bgr(np.array([[0, 200]], np.uint8), "mono8").tolist() == [[[0] * 3, [200] * 3]]


def _pair(enc, y0, u, y1, v):
    return np.array([[[u, y0], [v, y1]]] if enc == "yuv422" else [[[y0, u], [y1, v]]], np.uint8)


@pytest.mark.parametrize("enc", YUV)
def test_to_bgr_yuv_gray_by_hand(enc):
    # Video-range BT.601 (OpenCV's convention): 1.164 * (Y - 16) -> 128 maps to 130, 16 -> 0,
    # 235 -> 255. Full range: Y = 128 stays 128.
    assert to_bgr(_pair(enc, 128, 128, 128, 128), enc).tolist() == [[[130] * 3] * 2]
    assert to_bgr(_pair(enc, 16, 128, 235, 128), enc).tolist() == [[[0] * 3, [255] * 3]]
    full = to_bgr(_pair(enc, 128, 128, 128, 128), enc, yuv_full_range=True)
    assert full.tolist() == [[[128] * 3] * 2]


@pytest.mark.parametrize("enc", YUV)
def test_to_bgr_yuv_colour_by_hand(enc):
    # BT.601 video-range red: Y=81, U=90, V=240 -> R = 1.164*65 + 1.596*112 = 254.4, G ~ 0, B ~ 0
    b, g, r = to_bgr(_pair(enc, 81, 90, 81, 240), enc)[0, 0].tolist()
    assert r >= 252 and g <= 2 and b <= 2
    b, g, r = to_bgr(_pair(enc, 81, 90, 81, 240), enc, yuv_full_range=True)[0, 0].tolist()
    # full range: R = 81 + 1.402*112 = 238.0, G = 81 + 0.344*38 - 0.714*112 = 14.1, B = 81 - 67.3
    assert (r, g, b) == (238, 14, 14)


@pytest.mark.skipif(cv2 is None, reason="cv2 not importable")
@pytest.mark.parametrize("enc", YUV)
@given(st.data())
def test_to_bgr_yuv_matches_cv2(enc, data):
    from origami_arm_vs.vision.image import _yuv_to_bgr
    h = data.draw(st.integers(1, 8))
    w = data.draw(st.integers(1, 8)) * 2
    a = data.draw(hnp.arrays(np.uint8, (h, w, 2)))
    code = cv2.COLOR_YUV2BGR_UYVY if enc == "yuv422" else cv2.COLOR_YUV2BGR_YUY2
    ref = cv2.cvtColor(a, code).astype(int)
    assert np.abs(_yuv_to_bgr(a, enc, False).astype(int) - ref).max() <= 2  # numpy path
    assert np.abs(to_bgr(a, enc).astype(int) - ref).max() <= 2              # public (cv2) path


@pytest.mark.parametrize("enc", YUV)
def test_to_bgr_yuv_numpy_path_on_a_padded_view(enc):
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (5, 8, 2), dtype=np.uint8)
    view = to_array(from_array(a, enc, step_padding=6))
    np.testing.assert_array_equal(to_bgr(view, enc), to_bgr(a, enc))


def test_zero_size_image():
    f = from_array(np.zeros((0, 4, 3), np.uint8), "bgr8")
    assert (f.height, f.step, f.data) == (0, 12, b"")
    assert to_array(f).shape == (0, 4, 3)
    assert to_bgr(to_array(f), "bgr8").shape == (0, 4, 3)
