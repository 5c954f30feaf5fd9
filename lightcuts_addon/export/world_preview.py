"""A world evaluated inside Blender's own process, for preview thumbnails and the viewport's
first image: the Cycles bake of world.py starts a child Blender (seconds), which a thumbnail
must never do and a first image cannot wait for.

`quick_bake` has the signature and result of `world.bake_world` (pass it as `export_world(...,
bake=quick_bake)`), in order of preference:

1. the Cycles bake of this very world when the bake cache has it (exact: a render or the
   viewport baked it before);
2. a Background whose colour is an Environment Texture (optionally through a Mapping node from
   the Texture Coordinate's Generated output, which for a world is the view direction) and
   whose strength is a constant: the image is sampled here, as Cycles maps it;
3. anything else (sky textures, procedural graphs): the world's viewport display colour, as a
   constant (said so in the WorldExport's warning).
"""
import math
import time
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from .. import compat
from ..settings import DEFAULTS
from .textures import image_texture
from .world import BakeJob
from .world import linked_from as _linked

#: Images read for quick bakes, by (name, file path, size): thumbnails of one world reuse them.
_IMAGES = {}


def _euler_matrix(rx, ry, rz):
    """Blender's XYZ Euler rotation (X applied first)."""
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


def _mapping(node, d):
    """A Mapping node applied to directions `d` (n, 3), for its vector types."""
    loc = np.array(node.inputs['Location'].default_value[:3], np.float64) if 'Location' in node.inputs else 0.0
    rot = _euler_matrix(*node.inputs['Rotation'].default_value[:3])
    scale = np.array(node.inputs['Scale'].default_value[:3], np.float64)
    kind = node.vector_type
    if kind == 'TEXTURE':  # the inverse of POINT
        return ((d - loc) @ rot) / np.where(scale == 0, 1.0, scale)
    out = (d * scale) @ rot.T
    return out + loc if kind == 'POINT' else out


def _environment_graph(world):
    """(environment texture node, mapping node or None, strength) when the world is Background <-
    Environment Texture [<- Mapping <- Texture Coordinate.Generated], else None."""
    tree = compat.shader_tree(world)
    if tree is None:
        return None
    out = next((n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputWorld' and n.is_active_output), None) or \
        next((n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputWorld'), None)
    bg = _linked(out.inputs['Surface']) if out is not None else None
    if bg is None or bg[0].bl_idname != 'ShaderNodeBackground' or bg[0].inputs['Strength'].is_linked:
        return None
    bg = bg[0]
    env = _linked(bg.inputs['Color'])
    if env is None or env[0].bl_idname != 'ShaderNodeTexEnvironment' or env[0].image is None:
        return None
    env = env[0]
    if env.projection != 'EQUIRECTANGULAR':
        return None
    mapping = None
    src = _linked(env.inputs['Vector'])
    if src is not None:
        if src[0].bl_idname == 'ShaderNodeMapping':
            mapping = src[0]
            if any(s.is_linked for s in mapping.inputs if s.name != 'Vector'):
                return None
            src = _linked(mapping.inputs['Vector'])
        if src is not None and not (src[0].bl_idname == 'ShaderNodeTexCoord' and src[1].name == 'Generated'):
            return None
    strength = float(bg.inputs['Strength'].default_value)
    return env, mapping, strength if math.isfinite(strength) else 0.0


def _image(env):
    img = env.image
    key = (img.name_full, img.filepath, tuple(img.size))
    tex = _IMAGES.get(key)
    if tex is None:
        tex, _warning = image_texture(SimpleNamespace(image=img, name=env.name, interpolation=env.interpolation,
                                                      extension='REPEAT'))
        if tex is None:
            return None
        _IMAGES.clear()  # one image at a time: HDRIs are large
        _IMAGES[key] = tex
    return tex


def environment_map(world, width, height, samples=4):
    """(map (height, width, 3) row 0 = top, description) evaluated here, or (None, why not);
    `samples` per map pixel: 4 (2x2) or 1."""
    graph = _environment_graph(world)
    if graph is None:
        return None, "not an environment texture"
    env, mapping, strength = graph
    tex = _image(env)
    if tex is None:
        return None, f"image '{env.image.name}' could not be read"
    # A map pixel averages the image over its footprint, as Cycles' bake does with its samples and
    # pixel filter: the image box-filtered down to about twice the map's resolution, then 2x2
    # samples per map pixel (or to the map's resolution, then one sample).
    h0, w0, _ = tex.pixels.shape
    over = 2 if samples > 1 else 1
    k = max(1, min(w0 // (over * width), h0 // (over * height)))
    if k > 1:
        px = tex.pixels[:h0 // k * k, :w0 // k * k]
        tex = replace(tex, pixels=px.reshape(h0 // k, k, w0 // k, k, 3).mean((1, 3)).astype(np.float32),
                      encoded=None)  # averaged: linear values
    rgb = np.zeros((height * width, 3), np.float32)
    offsets = ((0.5, 0.5),) if samples == 1 else ((0.25, 0.25), (0.25, 0.75), (0.75, 0.25), (0.75, 0.75))
    for oy, ox in offsets:
        d = _directions(height, width, ox, oy)
        if mapping is not None:
            d = _mapping(mapping, d)
        # Cycles' equirectangular lookup (the same convention as world.lookup).
        u = 0.5 - np.arctan2(d[:, 1], d[:, 0]) / (2.0 * math.pi)
        v = 0.5 + np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])) / math.pi
        rgb += tex.sample(np.column_stack([u, v]))
    rgb *= np.float32(strength / len(offsets))
    return rgb.reshape(height, width, 3), f"environment texture '{env.image.name}' sampled in Blender's process"


def _directions(h, w, ox, oy):
    """Unit directions (h * w, 3) at offset (ox, oy) inside each pixel of an equirectangular map
    (row 0 = top; (0.5, 0.5) are world.pixel_directions' centres)."""
    el = (0.5 - (np.arange(h) + oy) / h) * math.pi
    phi = 2.0 * math.pi * (0.5 - (np.arange(w) + ox) / w)
    ce = np.cos(el)[:, None]
    d = np.stack([ce * np.cos(phi)[None, :], ce * np.sin(phi)[None, :], np.broadcast_to(np.sin(el)[:, None], (h, w))],
                 axis=-1)
    return d.reshape(-1, 3)


def cached_bake(world, frame, width, height):
    """The Cycles bake of `world` from the bake cache, (map, patch, azimuth), or None (nothing is baked)."""
    for w in dict.fromkeys((width, DEFAULTS.environment_resolution)):
        job = BakeJob(world, frame, w, w // 2, prepare=False)
        if job.cached:
            return job.load()
    return None


def quick_bake(world, frame, width=1024, height=512, cache_dir=None, max_width=512, samples=4, look_up=True):
    """`world.bake_world` without a child process (module docstring): (map, patch, seconds, cached,
    azimuth: 0 but for a map from the bake cache).
    The map is at most `max_width` wide (plenty for the median cut and a small image's background).
    `look_up=False`: the caller knows the bake cache misses (its key hashes every image the world
    reads: a tenth of a second for a packed 2k HDRI)."""
    t0 = time.perf_counter()
    hit = cached_bake(world, frame, width, height) if look_up else None
    if hit is not None:
        return hit[0], hit[1], time.perf_counter() - t0, True, hit[2]
    w = min(int(width), int(max_width))
    env, _why = environment_map(world, w, w // 2, samples)
    if env is None:
        rgb = np.nan_to_num(np.array(world.color[:3], np.float32), nan=0.0)
        env = np.broadcast_to(np.maximum(rgb, 0.0), (w // 2, w, 3)).copy()
    return env, None, time.perf_counter() - t0, False, 0.0


def describe(world, frame, width, look_up=True):
    """What `quick_bake` uses for `world` (for the warning of a preview or a first viewport image)."""
    if look_up and cached_bake(world, frame, width, width // 2) is not None:
        return "the cached Cycles bake"
    env = _environment_graph(world)
    if env is not None:
        return f"environment texture '{env[0].image.name}' sampled in Blender's process"
    return "its viewport colour (a constant: this graph needs the Cycles bake)"
