"""How much of a surface is there (bpy side): Principled Alpha, the Transparent BSDF and the
Holdout, alone or mixed with a BSDF by a Mix Shader with a constant or image factor, and a
volume-only material's surface, which Cycles does not render (rays pass it).

A surface is `w * BSDF + (1 - w) * rest` with `w` the opacity, per point (a constant times an
image factor) and `rest` either see-through with a colour (Transparent BSDF; white for
Principled Alpha and volume boundaries) or a holdout (alpha 0, black), as Cycles weights its
closures. The pipeline's transparency.py walks eye and shadow rays through it."""
import math
from dataclasses import dataclass

import numpy as np

from .textures import Texture, image_texture

#: Weights of Cycles' colour-to-float conversion (`linear_rgb_to_gray`, Rec.709 luminance) for a
#: Color output linked to a factor socket.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)

#: Shader nodes that are a surface's "rest": see-through or holdout.
TRANSPARENT, HOLDOUT = 'ShaderNodeBsdfTransparent', 'ShaderNodeHoldout'


@dataclass
class Opacity:
    """The BSDF's weight at a point and what the rest of the surface is."""
    value: float = 1.0  # constant part of the BSDF weight
    texture: object = None  # textures.Texture holding a factor in all three channels, or None
    invert: bool = False  # the weight is value * (1 - factor) instead of value * factor
    transparent: tuple = (1.0, 1.0, 1.0)  # colour of the rest when it is see-through
    holdout: bool = False  # the rest is a holdout

    @property
    def opaque(self):
        return self.texture is None and self.value >= 1.0

    def at(self, uv, k):
        """The BSDF weight (k,) float64 of k points at UVs (k, 2) (unused when untextured)."""
        if self.texture is None:
            return np.full(k, self.value)
        f = self.texture.sample(uv)[:, 0].astype(np.float64)
        f = np.clip(f, 0.0, 1.0)
        return self.value * (1.0 - f if self.invert else f)

    def times(self, value, texture, invert=False):
        """This opacity multiplied by a factor `value` x `texture` (a second texture is not
        supported: the caller names it and keeps this one's)."""
        tex, inv = (self.texture, self.invert) if self.texture is not None else (texture, invert)
        return Opacity(self.value * value, tex, inv, self.transparent, self.holdout)


def factor_texture(node, socket_name):
    """A single-channel Texture of an Image Texture node's Alpha or (luminance of) Color output."""
    if socket_name == 'Alpha':
        img = node.image
        if img is None or img.size[0] == 0 or img.size[1] == 0:
            return None, f"image texture node '{node.name}' has no image"
        w, h = img.size[:2]
        ch = img.channels
        buf = np.empty(w * h * ch, np.float32)
        img.pixels.foreach_get(buf)
        a = buf.reshape(h, w, ch)[..., 3] if ch == 4 else np.ones((h, w), np.float32)
        a = np.where(np.isfinite(a), a, 0.0)
        interp = 'Closest' if node.interpolation == 'Closest' else 'Linear'
        return Texture(np.ascontiguousarray(np.repeat(a[..., None], 3, axis=2), np.float32), interp,
                       node.extension, img.name), None
    tex, warn = image_texture(node)
    if tex is None:
        return None, warn
    lum = tex.pixels @ LUMINANCE
    return Texture(np.ascontiguousarray(np.repeat(lum[..., None], 3, axis=2), np.float32), tex.interpolation,
                   tex.extension, tex.name), warn


def factor_input(mat, sock, warnings, what):
    """(constant, texture or None) of a factor socket (Alpha, Fac) in [0, 1]: unlinked, or an
    Image Texture's Alpha or Color output (luminance)."""
    v = float(sock.default_value)
    v = min(max(v, 0.0), 1.0) if math.isfinite(v) else 1.0
    if not sock.is_linked:
        return v, None
    link = sock.links[0]
    node = link.from_node
    while node.bl_idname == 'NodeReroute' and node.inputs[0].is_linked:
        link = node.inputs[0].links[0]
        node = link.from_node
    if node.bl_idname != 'ShaderNodeTexImage':
        warnings.append(f"material '{mat.name}': {what} linked to '{node.bl_idname}' is not supported, using its "
                        f"value {v:g}")
        return v, None
    tex, warn = factor_texture(node, link.from_socket.name)
    if warn:
        warnings.append(f"material '{mat.name}': {warn}")
    if tex is None:
        return v, None
    if float(tex.pixels.min()) >= 1.0:
        return 1.0, None  # an opaque alpha channel: no see-through part anywhere
    return 1.0, tex


def _shader_of(sock):
    if not sock.is_linked:
        return None
    node = sock.links[0].from_node
    while node.bl_idname == 'NodeReroute' and node.inputs[0].is_linked:
        node = node.inputs[0].links[0].from_node
    return node


def _rest(node):
    """An Opacity of weight 0 for a Transparent BSDF / Holdout / nothing (None: black, opaque)."""
    if node is None:
        return Opacity(0.0, transparent=(0.0, 0.0, 0.0))
    if node.bl_idname == TRANSPARENT:
        c = tuple(float(x) if math.isfinite(x) else 0.0 for x in node.inputs['Color'].default_value[:3])
        return Opacity(0.0, transparent=tuple(min(max(x, 0.0), 1.0) for x in c))
    if node.bl_idname == HOLDOUT:
        return Opacity(0.0, transparent=(0.0, 0.0, 0.0), holdout=True)
    return None


def resolve(mat, node, warnings):
    """(the BSDF node or None, Opacity) of the shader at a material's Surface output: a
    Transparent BSDF or Holdout alone, or mixed with one BSDF by a Mix Shader."""
    bsdf, op = _resolve(mat, node, warnings)
    c = op.transparent
    if not op.opaque and not op.holdout and max(c) - min(c) > 1e-6:
        warnings.append(f"material '{mat.name}': its coloured transparency shadows in grey (the colour's mean): "
                        f"shadow rays carry one transmittance")
    return bsdf, op


def _resolve(mat, node, warnings):
    rest = _rest(node)
    if rest is not None:
        if node.bl_idname == TRANSPARENT and node.inputs['Color'].is_linked:
            warnings.append(f"material '{mat.name}': linked Transparent BSDF Color is not supported, using its value")
        return None, rest
    if node.bl_idname != 'ShaderNodeMixShader':
        return node, Opacity()
    a, b = _shader_of(node.inputs[1]), _shader_of(node.inputs[2])
    ra, rb = _rest(a), _rest(b)
    if (ra is None) == (rb is None):
        return node, Opacity()  # two BSDFs (or two see-through parts): the caller names the Mix Shader
    fac, tex = factor_input(mat, node.inputs['Fac'], warnings, "Mix Shader Fac")
    # Mix = (1 - fac) * first + fac * second: the BSDF's weight is fac when it is second.
    bsdf, rest = (b, ra) if ra is not None else (a, rb)
    bsdf_second = ra is not None
    if tex is None:
        w = fac if bsdf_second else 1.0 - fac
        return bsdf, Opacity(w, None, False, rest.transparent, rest.holdout)
    return bsdf, Opacity(1.0, tex, not bsdf_second, rest.transparent, rest.holdout)
