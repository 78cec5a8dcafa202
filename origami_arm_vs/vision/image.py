"""``sensor_msgs/Image`` <-> numpy, without cv_bridge (which pip cannot install).

The functions work on :class:`ImageFields` — the six fields a ``sensor_msgs/Image`` carries — so
this module stays pure Python + numpy and the node adapter does the copying of fields::

    f = ImageFields(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step, msg.data)
    bgr = to_bgr(to_array(f), f.encoding)

Supported encodings (:data:`ENCODINGS`; names as in ``sensor_msgs/image_encodings.hpp``):

===============  ==================  ========  ===  ===================================
encoding         array shape         dtype     bpp  bytes of one pixel / pixel pair
===============  ==================  ========  ===  ===================================
``bgr8``         ``(h, w, 3)``       uint8     3    B G R
``rgb8``         ``(h, w, 3)``       uint8     3    R G B
``bgra8``        ``(h, w, 4)``       uint8     4    B G R A
``rgba8``        ``(h, w, 4)``       uint8     4    R G B A
``mono8``        ``(h, w)``          uint8     1    Y
``mono16``       ``(h, w)``          uint16    2    ``>u2`` if ``is_bigendian`` else ``<u2``
``yuv422``       ``(h, w, 2)``       uint8     2    U Y0 V Y1  (UYVY), width must be even
``yuv422_yuy2``  ``(h, w, 2)``       uint8     2    Y0 U Y1 V  (YUYV), width must be even
===============  ==================  ========  ===  ===================================

The two 4:2:2 encodings are handed over as their raw packed bytes, two per pixel, exactly as
cv_bridge does: for UYVY ``a[r, 2k] = (U, Y0)`` and ``a[r, 2k + 1] = (V, Y1)``; for YUYV
``a[r, 2k] = (Y0, U)`` and ``a[r, 2k + 1] = (Y1, V)``. :func:`to_bgr` decodes them.

Frames: row-major, origin at the top-left pixel; ``a[v, u]`` is the pixel in row ``v`` (downwards)
and column ``u`` (rightwards), the same convention as the camera model. Row ``v`` starts at byte
``v * step`` of ``data``; the ``step - width * bpp`` bytes at the end of each row are padding and
are ignored on input and written as zeros on output.

"No extra copies": :func:`to_array` copies no pixel data. It builds an ``np.ndarray`` directly on
the buffer of ``data`` (``bytes``, ``bytearray``, ``memoryview`` or the ``array.array('B')`` rclpy
uses) with strides ``(step, bpp[, 1])``, so padded rows stay padded and the array shares memory
with the message. It is read-only when ``data`` is ``bytes``, and a ``mono16`` array keeps the
message's byte order in its dtype (``>u2``/``<u2``; its values are correct either way — call
``.astype(np.uint16)`` for native order). :func:`from_array` necessarily copies once, into the
``bytes`` of the new message. :func:`to_bgr` returns its input unchanged when that already is a
C-contiguous ``bgr8`` array, and otherwise one new C-contiguous array (what OpenCV wants).

YUV -> BGR uses ITU-R BT.601 in video range (Y in 16..235, chroma centred on 128) with the same
20-bit fixed-point arithmetic as OpenCV's ``COLOR_YUV2BGR_UYVY``/``COLOR_YUV2BGR_YUY2`` — so the
result does not depend on whether cv2 is installed (cv2, when importable, is only a fast path).
``Y = 128, U = V = 128`` therefore decodes to gray 130 (``1.164 * (128 - 16)``), not 128; pass
``yuv_full_range=True`` for full-range (JPEG/JFIF) YUV, where it decodes to 128.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from origami_arm_vs.errors import InvalidInputError

__all__ = ["ENCODINGS", "ImageFields", "to_array", "from_array", "to_bgr"]

#: encoding name -> (channels, dtype, bytes per pixel). ``mono16``'s byte order comes from
#: ``is_bigendian``; the dtype here is the native one.
ENCODINGS: dict[str, tuple[int, np.dtype, int]] = {
    "bgr8": (3, np.dtype(np.uint8), 3),
    "rgb8": (3, np.dtype(np.uint8), 3),
    "bgra8": (4, np.dtype(np.uint8), 4),
    "rgba8": (4, np.dtype(np.uint8), 4),
    "mono8": (1, np.dtype(np.uint8), 1),
    "mono16": (1, np.dtype(np.uint16), 2),
    "yuv422": (2, np.dtype(np.uint8), 2),        # UYVY
    "yuv422_yuy2": (2, np.dtype(np.uint8), 2),   # YUYV
}
_YUV = ("yuv422", "yuv422_yuy2")


@dataclass(frozen=True)
class ImageFields:
    """What a ``sensor_msgs/Image`` carries, the header aside; ``data`` is any bytes-like."""

    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: bytes


def _spec(encoding) -> tuple[int, np.dtype, int]:
    try:
        return ENCODINGS[encoding]
    except (KeyError, TypeError):
        raise InvalidInputError(
            f"unsupported image encoding {encoding!r}; use one of {', '.join(ENCODINGS)} "
            "(e.g. set the camera driver's pixel format to bgr8 or yuv422)") from None


def _dtype(encoding: str, is_bigendian) -> np.dtype:
    dt = _spec(encoding)[1]
    if dt.itemsize == 1:
        return dt
    return dt.newbyteorder(">" if is_bigendian else "<")


def _shape(encoding: str, height: int, width: int) -> tuple[int, ...]:
    channels = _spec(encoding)[0]
    return (height, width) if channels == 1 else (height, width, channels)


def _check_int(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(f"image {name} must be an integer, got {value!r}")
    if value < 0:
        raise InvalidInputError(f"image {name} must be >= 0, got {value}")
    return int(value)


def to_array(f: ImageFields) -> np.ndarray:
    """The pixels of ``f`` as an array viewing ``f.data`` (no copy); shapes as in the table above.

    Raises :class:`InvalidInputError` for an unsupported encoding, ``step < width * bpp``,
    ``len(data) < step * height``, or an odd width with a yuv422 encoding.
    """
    channels, _, bpp = _spec(f.encoding)
    height = _check_int("height", f.height)
    width = _check_int("width", f.width)
    step = _check_int("step", f.step)
    if f.encoding in _YUV and width % 2:
        raise InvalidInputError(
            f"{f.encoding} packs two pixels per chroma pair, so the width must be even, got "
            f"{width}; check the camera's configured resolution")
    if step < width * bpp:
        raise InvalidInputError(
            f"image step {step} is smaller than width * bytes per pixel = {width} * {bpp} = "
            f"{width * bpp} for {f.encoding}; the message's step or encoding is wrong")
    try:
        buf = memoryview(f.data)
    except TypeError:
        raise InvalidInputError(
            f"image data must be bytes-like (bytes, bytearray, array.array('B')), got "
            f"{type(f.data).__name__}") from None
    if buf.nbytes < step * height:
        raise InvalidInputError(
            f"image data has {buf.nbytes} bytes but step * height = {step} * {height} = "
            f"{step * height} are needed; the message is truncated")
    if not buf.c_contiguous or buf.itemsize != 1 or buf.ndim != 1:
        buf = buf.cast("B") if buf.c_contiguous else memoryview(buf.tobytes())
    dtype = _dtype(f.encoding, f.is_bigendian)
    shape = _shape(f.encoding, height, width)
    strides = (step, bpp) if channels == 1 else (step, bpp, 1)
    if height == 0 or width == 0:
        return np.zeros(shape, dtype)
    return np.ndarray(shape, dtype=dtype, buffer=buf, offset=0, strides=strides)


def _check_array(a, encoding: str) -> np.ndarray:
    _spec(encoding)
    if not isinstance(a, np.ndarray):
        raise TypeError(f"expected a numpy array, got {type(a).__name__}")
    want = _spec(encoding)[1]
    if a.dtype.kind != want.kind or a.dtype.itemsize != want.itemsize:
        raise InvalidInputError(
            f"{encoding} needs a {want.name} array, got {a.dtype}; convert with "
            f".astype(np.{want.name}) or pick the matching encoding")
    channels = _spec(encoding)[0]
    ok = a.ndim == 2 if channels == 1 else (a.ndim == 3 and a.shape[2] == channels)
    if not ok:
        want_shape = "(h, w)" if channels == 1 else f"(h, w, {channels})"
        raise InvalidInputError(
            f"{encoding} needs an array of shape {want_shape}, got {a.shape}")
    if encoding in _YUV and a.shape[1] % 2:
        raise InvalidInputError(
            f"{encoding} needs an even width (two pixels share one chroma pair), got {a.shape[1]}")
    return a


def from_array(a: np.ndarray, encoding: str, is_bigendian: bool = False,
               step_padding: int = 0) -> ImageFields:
    """The inverse of :func:`to_array`: the fields of an Image holding ``a`` (one copy, to bytes).

    ``a`` must have the dtype and shape of ``encoding`` (table above). ``is_bigendian`` sets the
    byte order of ``mono16`` data (and is recorded for the others, where it means nothing);
    ``step_padding`` zero bytes end each row, so ``step = width * bpp + step_padding``.
    """
    _check_array(a, encoding)
    padding = _check_int("step_padding", step_padding)
    _, _, bpp = _spec(encoding)
    height, width = a.shape[:2]
    row = width * bpp
    packed = np.ascontiguousarray(a, dtype=_dtype(encoding, is_bigendian))
    flat = packed.view(np.uint8).reshape(height, row)
    if padding:
        out = np.zeros((height, row + padding), np.uint8)
        out[:, :row] = flat
        flat = out
    return ImageFields(height=int(height), width=int(width), encoding=encoding,
                       is_bigendian=int(bool(is_bigendian)), step=row + padding,
                       data=flat.tobytes())


# OpenCV's fixed-point BT.601 video-range coefficients (modules/imgproc, cvtcolor yuv), 2**20 scale.
_SHIFT = 20
_CY, _CUB, _CUG, _CVG, _CVR = 1220542, 2116026, -409993, -852492, 1673527


def _yuv_planes(a: np.ndarray, encoding: str):
    if encoding == "yuv422":          # U Y0 V Y1
        y, u, v = a[..., 1], a[:, 0::2, 0], a[:, 1::2, 0]
    else:                             # Y0 U Y1 V
        y, u, v = a[..., 0], a[:, 0::2, 1], a[:, 1::2, 1]
    u = np.repeat(u.astype(np.int32) - 128, 2, axis=1)
    v = np.repeat(v.astype(np.int32) - 128, 2, axis=1)
    return y.astype(np.int32), u, v


def _yuv_to_bgr(a: np.ndarray, encoding: str, full_range: bool) -> np.ndarray:
    y, u, v = _yuv_planes(a, encoding)
    out = np.empty(a.shape[:2] + (3,), np.uint8)
    if full_range:
        yf = y.astype(np.float32)
        bgr = (yf + 1.772 * u, yf - 0.344136 * u - 0.714136 * v, yf + 1.402 * v)
        for c, val in enumerate(bgr):
            out[..., c] = np.clip(np.rint(val), 0, 255)
        return out
    ys = np.maximum(y - 16, 0) * _CY
    half = 1 << (_SHIFT - 1)
    bgr = (ys + half + _CUB * u, ys + half + _CUG * u + _CVG * v, ys + half + _CVR * v)
    for c, val in enumerate(bgr):
        out[..., c] = np.clip(val >> _SHIFT, 0, 255)
    return out


def to_bgr(a: np.ndarray, encoding: str, *, yuv_full_range: bool = False) -> np.ndarray:
    """Any supported image array (as :func:`to_array` returns it) as a C-contiguous bgr8 array.

    rgb8/rgba8/bgra8 are reordered (alpha dropped), mono8 is replicated into the three channels,
    mono16 keeps its high byte (``>> 8``), yuv422 (UYVY) and yuv422_yuy2 (YUYV) are decoded with
    BT.601 — video range by default, matching OpenCV; ``yuv_full_range=True`` for full range.
    """
    _check_array(a, encoding)
    if encoding == "bgr8":
        return np.ascontiguousarray(a)
    if encoding in ("rgb8", "rgba8"):
        return np.ascontiguousarray(a[..., 2::-1])
    if encoding == "bgra8":
        return np.ascontiguousarray(a[..., :3])
    if encoding in ("mono8", "mono16"):
        gray = a if encoding == "mono8" else (a >> 8).astype(np.uint8)
        return np.repeat(gray[..., None], 3, axis=2)
    if a.shape[0] == 0 or a.shape[1] == 0:
        return np.zeros(a.shape[:2] + (3,), np.uint8)
    if not yuv_full_range:
        try:
            import cv2  # optional fast path; the numpy path below gives the same result
        except ImportError:
            cv2 = None
        if cv2 is not None:
            code = cv2.COLOR_YUV2BGR_UYVY if encoding == "yuv422" else cv2.COLOR_YUV2BGR_YUY2
            return cv2.cvtColor(np.ascontiguousarray(a), code)
    return _yuv_to_bgr(a, encoding, yuv_full_range)
