"""Viewing images of a comparison: PNG writing, sRGB encoding, difference images, false
colour (pure numpy + zlib, so they work inside Blender without extra packages). Reading
EXRs is `lightcuts_addon.exr`."""
import pathlib
import struct
import zlib

import numpy as np

from ..exr import read_exr  # noqa: F401  (the one EXR reader, here for the compare modules)


def srgb_encode(linear):
    """Linear [0, 1] -> sRGB-encoded [0, 1] (the standard sRGB curve, no view transform)."""
    x = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def to_uint8(x):
    return (np.clip(np.asarray(x, np.float64), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def write_png(path, img):
    """Write an (h, w), (h, w, 3) or (h, w, 4) image (uint8, or float in [0, 1]) as PNG."""
    img = np.asarray(img)
    if img.dtype != np.uint8:
        img = to_uint8(img)
    if img.ndim == 2:
        img = img[..., None]
    h, w, c = img.shape
    colour_type = {1: 0, 3: 2, 4: 6}[c]
    rows = np.ascontiguousarray(img).reshape(h, w * c)
    raw = b"".join(b"\x00" + rows[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    pathlib.Path(path).write_bytes(png)


def difference_image(img, ref, scale=1.0):
    """|img - ref| per channel, times `scale`, sRGB-encoded and clipped (linear difference,
    shown with the plain sRGB curve so x1 and x16 are comparable across engines)."""
    return srgb_encode(np.abs(np.asarray(img, np.float64) - ref) * scale)


# Stops of a dark-to-bright false-colour ramp (black, purple, red, orange, pale yellow).
_RAMP = np.array([[0.0, 0.0, 0.0], [0.28, 0.07, 0.47], [0.73, 0.21, 0.33],
                  [0.98, 0.55, 0.04], [0.99, 1.0, 0.64]])


def false_colour(values, vmax=None):
    """(h, w) values -> (h, w, 3) colours in [0, 1]: 0 is black, `vmax` (default: the
    maximum) the brightest stop, linear in between."""
    v = np.asarray(values, np.float64)
    vmax = float(np.max(v)) if vmax is None else float(vmax)
    t = np.clip(v / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(v)
    pos = t * (len(_RAMP) - 1)
    i = np.minimum(pos.astype(int), len(_RAMP) - 2)
    f = (pos - i)[..., None]
    return _RAMP[i] * (1.0 - f) + _RAMP[i + 1] * f


def colour_bar(width=256, height=12):
    return false_colour(np.tile(np.linspace(0.0, 1.0, width), (height, 1)), 1.0)
