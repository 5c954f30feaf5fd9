"""Image textures as numpy arrays, and their lookup at UV coordinates (vectorised).

Blender's `Image.pixels` gives the stored values: byte images in their colour space
(sRGB usually), float images in the working space. Everything here returns working-space RGB
(colour.py converts byte images with OpenColorIO, as Cycles does).
"""
from dataclasses import dataclass

import numpy as np

from .colour import REC709, srgb_to_linear, to_working_space, working_space


@dataclass
class Texture:
    pixels: np.ndarray  # (h, w, 3) float32 scene-linear, row 0 = bottom (v = 0), as Blender stores
    interpolation: str = 'Linear'  # 'Linear' | 'Closest' (Cubic/Smart sample as Linear)
    extension: str = 'REPEAT'  # 'REPEAT' | 'EXTEND' | 'CLIP' | 'MIRROR'
    name: str = ""
    #: (h, w, 3) float32 sRGB-encoded texels of a byte image that Cycles keeps sRGB-encoded, or
    #: None. Cycles interpolates those encoded values and decodes the result (`svm_image_texture`,
    #: NODE_IMAGE_COMPRESS_AS_SRGB): between a dark and a bright texel that is darker than
    #: interpolating the decoded ones (up to a third at high contrast), so `sample` does the same.
    encoded: np.ndarray = None

    def sample(self, uv):
        """RGB at (n, 2) UVs."""
        if self.encoded is not None and self.interpolation != 'Closest':
            return srgb_to_linear(self._interpolate(self.encoded, uv))
        return self._interpolate(self.pixels, uv)

    def _interpolate(self, pixels, uv):
        h, w, _ = pixels.shape
        u, v = uv[:, 0].astype(np.float64), uv[:, 1].astype(np.float64)
        outside = None
        if self.extension == 'CLIP':
            outside = (u < 0) | (u > 1) | (v < 0) | (v > 1)
        if self.extension == 'REPEAT':
            u, v = u - np.floor(u), v - np.floor(v)
        elif self.extension == 'MIRROR':
            u = 1.0 - np.abs(1.0 - np.mod(u, 2.0))
            v = 1.0 - np.abs(1.0 - np.mod(v, 2.0))
        x, y = u * w - 0.5, v * h - 0.5
        if self.interpolation == 'Closest':
            xi = self._wrap(np.floor(x + 0.5).astype(np.int64), w)
            yi = self._wrap(np.floor(y + 0.5).astype(np.int64), h)
            out = pixels[yi, xi]
        else:
            x0, y0 = np.floor(x), np.floor(y)
            fx, fy = (x - x0)[:, None], (y - y0)[:, None]
            x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
            xa, xb = self._wrap(x0, w), self._wrap(x0 + 1, w)
            ya, yb = self._wrap(y0, h), self._wrap(y0 + 1, h)
            p = pixels
            out = ((1 - fx) * (1 - fy) * p[ya, xa] + fx * (1 - fy) * p[ya, xb]
                   + (1 - fx) * fy * p[yb, xa] + fx * fy * p[yb, xb])
        out = np.asarray(out, np.float32)
        if outside is not None:
            out[outside] = 0.0
        return out

    def _wrap(self, i, n):
        return np.mod(i, n) if self.extension == 'REPEAT' else np.clip(i, 0, n - 1)

    def mean(self):
        return self.pixels.reshape(-1, 3).mean(0)


def image_texture(node):
    """A `Texture` from a ShaderNodeTexImage, or (None, warning)."""
    img = node.image
    if img is None:
        return None, f"image texture node '{node.name}' has no image"
    w, h = img.size[:2]
    if w == 0 or h == 0:
        return None, f"image '{img.name}' could not be loaded ({img.filepath})"
    ch = img.channels
    buf = np.empty(w * h * ch, np.float32)
    img.pixels.foreach_get(buf)
    px = buf.reshape(h, w, ch)[..., :3] if ch >= 3 else np.repeat(buf.reshape(h, w, ch)[..., :1], 3, axis=2)
    space = "Non-Color" if getattr(img.colorspace_settings, "is_data", False) else img.colorspace_settings.name
    warn = None
    encoded = None
    if not img.is_float:
        # Cycles keeps the bytes of an sRGB image in a Rec.709 file as they are and decodes after
        # interpolation (`Texture.encoded`); other colour spaces it converts first (measured:
        # an sRGB image in an ACEScg file interpolates converted texels, within 1% of Cycles per
        # pixel, tests/test_colour.py).
        if space == "sRGB" and working_space() == REC709:
            encoded = np.ascontiguousarray(px, np.float32)
        px, warn = to_working_space(px, space, f"image '{img.name}'")
    bad = ~np.isfinite(px)
    if bad.any():
        # Cycles zeroes non-finite texels of float images when it loads them.
        px = np.where(bad, 0.0, px)
        n_bad = int(bad.any(-1).sum())
        warn = (warn + "; " if warn else "") + f"image '{img.name}': {n_bad} texel(s) with NaN or infinite values " \
                                                f"read as 0"
    interp = 'Closest' if node.interpolation == 'Closest' else 'Linear'
    return Texture(np.ascontiguousarray(px, np.float32), interp, node.extension, img.name, encoded), warn
