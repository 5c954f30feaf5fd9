"""The world (background) -> directional point lights, and the radiance seen where eye
rays miss the geometry.

- A black world costs nothing. A constant Background colour becomes `n` directions spread
  evenly over the sphere (Fibonacci), each carrying an equal share `4 pi L / n` of the
  irradiance.
- Any other world node graph (Environment Texture with its Mapping, Sky Texture of every
  type with its sun disc, Background strength, mixes...) is evaluated by Cycles itself: a
  child Blender process renders the world alone to an equirectangular map (panoramic camera
  at the origin), cached by what it depends on (world_key.py). The map is then split into `n` regions of
  equal power by median cut (Debevec 2005, "A median cut algorithm for light probe
  sampling", in the spirit of the structured importance sampling of Agarwal et al. 2003
  that the seed cites): each region becomes one directional light at its power centroid
  carrying the region's exact irradiance, so the total power is exact, bright features
  (a sun disc) get many small regions and dim sky few large ones.

Equirectangular convention (Blender's): u = 0.5 - atan2(y, x) / (2 pi), v = 0.5 + elevation / pi;
map row 0 is the top (v = 1). A map may be turned about +Z by `azimuth` radians (every pixel's
azimuth plus it): an Environment Texture rotated about Z by a Mapping node (the usual way to turn an
HDRI) is baked on a grid turned with it, so that map pixels fall on the image's texels
(`texel_azimuth`); on Blender's grid the map would point-sample the image's bilinear interpolant
between texels and the background's bilinear look-up would interpolate it again, a blur of every
edge (hdri_objects, turned 60 degrees: 22% of the defaults' squared error against Cycles).
"""
import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field

import numpy as np

from .. import compat
from ..sampling import fibonacci_sphere
from .colour import working_space
from .lights import DIRECTIONAL, NO_SPOT_COS, NO_SPOT_SMOOTH, LightExport
from .world_key import world_cache_key


@dataclass
class WorldExport:
    kind: str  # 'BLACK' | 'CONSTANT' | 'MAP'
    constant: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))  # radiance
    env_map: np.ndarray = None  # (h, w, 3) float32 radiance, row 0 = top
    description: str = ""
    warnings: list = field(default_factory=list)
    bake_seconds: float = 0.0
    cached: bool = False
    name: str = ""  # the Blender world's name (messages)
    patch: object = None  # Patch: the zoomed render of the map's hot spot (a sun disc), or None
    azimuth: float = 0.0  # radians env_map is turned about +Z (module docstring)

    def radiance(self, directions):
        """Background radiance seen along unit `directions` (n, 3)."""
        n = len(directions)
        if self.kind == 'BLACK':
            return np.zeros((n, 3), np.float32)
        if self.kind == 'CONSTANT':
            return np.broadcast_to(self.constant.astype(np.float32), (n, 3)).copy()
        out = lookup(self.env_map, directions, self.azimuth)
        if self.patch is not None:
            # The hot spot (a sun disc) at the resolution of its zoomed render, not the map's.
            d = np.asarray(directions, np.float64)
            inside = self.patch.covers(d)
            if inside.any():
                out[inside] = self.patch.lookup(d[inside])
        return out


def bpy_abspath(path):
    import bpy
    return bpy.path.abspath(path) if path else ""


def classify(world):
    """('BLACK' | 'CONSTANT' | 'MAP', constant radiance or None, description)."""
    if world is None:
        return 'BLACK', None, "no world"
    tree = compat.shader_tree(world)
    if tree is None:
        c = np.array(world.color[:3], np.float64)
        return ('BLACK', None, "world colour is black") if c.max() <= 0 else ('CONSTANT', c, "world colour")
    out = next((n for n in tree.nodes
                if n.bl_idname == 'ShaderNodeOutputWorld' and n.is_active_output and n.target in {'ALL', 'CYCLES'}),
               None) or next((n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputWorld'), None)
    if out is None or not out.inputs['Surface'].is_linked:
        return 'BLACK', None, "world has no surface shader"
    node = out.inputs['Surface'].links[0].from_node
    if node.bl_idname == 'ShaderNodeBackground':
        col, strength = node.inputs['Color'], node.inputs['Strength']
        if not strength.is_linked and not math.isfinite(strength.default_value):
            return 'BLACK', None, f"world strength is {strength.default_value} (not a number: no light)"
        if not strength.is_linked and strength.default_value <= 0.0:
            return 'BLACK', None, "world strength is 0"
        if not col.is_linked and not strength.is_linked:
            # Non-finite channels count as 0, as in materials (what Cycles renders).
            c = np.nan_to_num(np.array(col.default_value[:3], np.float64), nan=0.0, posinf=0.0, neginf=0.0)
            c = c * strength.default_value
            return ('BLACK', None, "world is black") if c.max() <= 0 else ('CONSTANT', c, "constant background")
        src = col.links[0].from_node if col.is_linked else None
        kinds = {'ShaderNodeTexEnvironment': "environment texture", 'ShaderNodeTexSky': "sky texture"}
        what = kinds.get(src.bl_idname, f"node graph ({src.bl_idname})") if src is not None else "node graph"
        if src is not None and src.bl_idname == 'ShaderNodeTexSky':
            what = f"sky texture ({src.sky_type})"
        return 'MAP', None, what
    return 'MAP', None, f"node graph ({node.bl_idname})"


_BAKE_SCRIPT = r'''
import json, math, sys, bpy
import numpy as np
from mathutils import Vector
src, name, out_dir, w, h, samples, frame, patch_res, patch_fov, space, point, azimuth = \
    sys.argv[sys.argv.index("--") + 1:]
w, h, samples, patch_res, patch_fov, azimuth = int(w), int(h), int(samples), int(patch_res), float(patch_fov), \
    float(azimuth)
point = point == "1"
bpy.ops.wm.read_factory_settings(use_empty=True)
if hasattr(bpy.data, "colorspace") and bpy.data.colorspace.working_space != space:
    # Blender 5.0+: the map in the file's working space (the world's colours are in it already).
    bpy.ops.wm.set_working_color_space(working_space=space, convert_colors=False)
with bpy.data.libraries.load(src) as (data_from, data_to):
    data_to.worlds = [name]
sc = bpy.context.scene
sc.world = data_to.worlds[0]
sc.frame_set(int(frame))
cam = bpy.data.cameras.new("BakeCamera")
ob = bpy.data.objects.new("BakeCamera", cam)
sc.collection.objects.link(ob)
sc.camera = ob
sc.render.engine = 'CYCLES'
c = sc.cycles
c.device = 'CPU'; c.use_denoising = False; c.use_adaptive_sampling = False; c.seed = 0
sc.render.resolution_percentage = 100
sc.render.image_settings.file_format = 'OPEN_EXR'
sc.render.image_settings.color_depth = '32'

def render(path, rx, ry, spp, point):
    """One map: point samples at the pixel centres (a Gaussian 0.01 pixel wide: Cycles renders
    any Box filter 1 pixel wide, whatever its width) or the mean over each pixel (a 1-pixel box)."""
    sc.render.resolution_x, sc.render.resolution_y = rx, ry
    c.samples = spp
    c.pixel_filter_type, c.filter_width = ('GAUSSIAN', 0.01) if point else ('BOX', 1.0)
    sc.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path)
    a = np.empty(rx * ry * 4, np.float32)
    img.pixels.foreach_get(a)
    return a.reshape(ry, rx, 4)[::-1, :, :3]  # row 0 = top

cam.type = 'PANO'
cam.panorama_type = 'EQUIRECTANGULAR'
# Blender's equirectangular convention, turned about +Z by the map's azimuth (texel_azimuth).
ob.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2 + azimuth)
# A world made of an image (an Environment Texture): map pixels are point samples at the pixel
# centres (a 0.01-pixel filter, one sample: the world has no noise to average). Baked at the
# image's own width, a pixel centre falls on a texel centre and the map holds the texels
# themselves, which the background's bilinear look-up interpolates as Cycles does; a 1-pixel box
# averaged each texel with its neighbours (a B-spline blur; BAKE_FORMAT 3). A procedural world (a
# sky, gradients) keeps the box: a map pixel is then its mean over the pixel, whose sum is the
# world's exact power; point samples of a peaked sky (Hosek-Wilkie's circumsolar glow) missed it by 3%.
env = render(out_dir + "/env.exr", w, h, 1, True) if point else render(out_dir + "/env.exr", w, h, samples, False)
# The parent reads these .npy files, not the EXRs: an OpenEXR module loaded into a Blender built
# against another OpenEXR library crashes (Debian's Blender 4.3: SIGBUS).
np.save(out_dir + "/env.npy", np.ascontiguousarray(env, np.float32))
# A hot spot (a sun disc, a bright lamp in an HDRI) is smaller than a map pixel and its
# energy would be at the mercy of pixel sampling: render it again, zoomed in.
lum = env.sum(-1)
r, col = np.unravel_index(int(np.argmax(lum)), lum.shape)
el = (0.5 - (r + 0.5) / h) * math.pi
phi = 2 * math.pi * (0.5 - (col + 0.5) / w) + azimuth
info = {"patch": False, "azimuth": azimuth}
if lum[r, col] > 100.0 * max(float(np.median(lum)), 1e-12):
    d = Vector((math.cos(el) * math.cos(phi), math.cos(el) * math.sin(phi), math.sin(el)))
    cam.type = 'PERSP'
    cam.sensor_fit = 'AUTO'
    cam.angle = math.radians(patch_fov)
    ob.rotation_euler = d.to_track_quat('-Z', 'Y').to_euler()
    bpy.context.view_layer.update()
    # The hot spot's pixels keep a 1-pixel box: a sun disc's edge pixels then carry its exact area.
    np.save(out_dir + "/patch.npy", np.ascontiguousarray(render(out_dir + "/patch.exr", patch_res, patch_res,
                                                               max(samples, 16), False), np.float32))
    info = {"patch": True, "fov": math.radians(patch_fov), "matrix": [list(v) for v in ob.matrix_world.to_3x3()],
            "azimuth": azimuth}
with open(out_dir + "/info.json", "w") as f:
    json.dump(info, f)
'''


def _blender_command(script_path, args):
    import bpy
    binary = bpy.app.binary_path
    if binary and os.path.basename(binary).lower().startswith("blender"):
        return [binary, "-b", "--factory-startup", "--python", script_path, "--"] + args
    # Blender as a Python module: the same interpreter can import bpy.
    return [sys.executable, script_path, "--"] + args


@dataclass
class Patch:
    """A zoomed-in render around the map's hot spot (perspective camera)."""
    radiance: np.ndarray  # (p, p, 3), row 0 = top
    matrix: np.ndarray  # (3, 3) camera to world rotation
    fov: float  # full angle (radians)

    def directions_and_solid_angles(self):
        p = self.radiance.shape[0]
        t = math.tan(self.fov / 2.0)
        x = ((np.arange(p) + 0.5) / p - 0.5) * 2.0 * t
        y = (0.5 - (np.arange(p) + 0.5) / p) * 2.0 * t
        X, Y = np.meshgrid(x, y)
        local = np.stack([X, Y, -np.ones_like(X)], -1)
        norm = np.linalg.norm(local, axis=-1)
        d = (local / norm[..., None]) @ self.matrix.T
        omega = (2.0 * t / p) ** 2 / norm ** 3  # pixel area x cos^3 / f^2 with f = 1
        return d, omega

    def lookup(self, directions):
        """Radiance (k, 3) of the patch pixel each unit direction falls in (nearest)."""
        p = self.radiance.shape[0]
        t = math.tan(self.fov / 2.0)
        local = np.asarray(directions, np.float64) @ self.matrix
        z = np.maximum(-local[:, 2], 1e-12)
        col = np.clip(((local[:, 0] / z) / (2.0 * t) + 0.5) * p, 0, p - 1).astype(np.int64)
        row = np.clip((0.5 - (local[:, 1] / z) / (2.0 * t)) * p, 0, p - 1).astype(np.int64)
        return self.radiance[row, col].astype(np.float32)

    def covers(self, directions):
        """Which unit directions fall inside the patch's view."""
        local = directions @ self.matrix  # world -> camera (orthonormal)
        t = math.tan(self.fov / 2.0)
        z = -local[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return (z > 0) & (np.abs(local[..., 0] / z) < t) & (np.abs(local[..., 1] / z) < t)


#: Changes when the bake cache's files change (2: the maps as .npy beside the EXRs; 3: box-filtered
#: map pixels instead of Cycles' default 1.5-pixel Blackman-Harris filter; 4: point-sampled map pixels
#: where the world uses an Environment Texture, the texels of an image baked at its width; 5: the
#: grid turned with a Mapping node's rotation about Z, `azimuth` in info.json).
BAKE_FORMAT = 5


class BakeJob:
    """One Cycles bake of a world into its equirectangular map (see `bake_world`), in two halves:
    the constructor reads Blender (the world's fingerprint, the cache look-up, and on a miss the
    world written to a temporary .blend), so it runs on Blender's main thread; `run()` starts the
    child Blender process when the cache missed and may run on any thread (the viewport bakes
    while it renders); `load()` reads the cached result."""

    def __init__(self, world, frame, width=1024, height=512, samples=8, patch_res=96, patch_fov=3.0,
                 cache_dir=None, prepare=True):
        """`prepare=False`: only look the bake up in the cache (`run` then does nothing)."""
        import bpy
        self.point = uses_environment_texture(world)
        azimuth = texel_azimuth(world, width) if self.point else 0.0
        key = world_cache_key(world, frame, width, height, samples, patch_res, patch_fov, BAKE_FORMAT, self.point)
        self.cache = pathlib.Path(cache_dir or os.path.join(tempfile.gettempdir(), "lightcuts-world-cache")) / key
        self.name = world.name
        self._tmp = None
        self._cmd = None
        if prepare and not self.cached:
            self._tmp = tempfile.mkdtemp(prefix="lightcuts-world-")
            src = os.path.join(self._tmp, "world.blend")
            bpy.data.libraries.write(src, {world}, path_remap='ABSOLUTE', fake_user=True)
            script = os.path.join(self._tmp, "bake.py")
            with open(script, "w") as f:
                f.write(_BAKE_SCRIPT)
            os.makedirs(os.path.join(self._tmp, "out"))
            self._cmd = _blender_command(script, [src, world.name, os.path.join(self._tmp, "out"), str(width),
                                                  str(height), str(samples), str(frame), str(patch_res),
                                                  str(patch_fov), working_space(), "1" if self.point else "0",
                                                  repr(azimuth)])

    @property
    def cached(self):
        return (self.cache / "info.json").exists()

    def run(self, nice=0):
        """Bake now unless the cache has it (a child Blender process, seconds; `nice` lowers its
        priority, so that it leaves the cores to a viewport rendering meanwhile). Raises RuntimeError."""
        if self._cmd is None or self.cached:
            return
        try:
            out = os.path.join(self._tmp, "out")
            # The child gets a user directory of its own: starting Blender with factory settings
            # in the user's directory would make it tidy away the wheels of extensions it does
            # not have enabled, this one included.
            env = dict(os.environ, BLENDER_USER_RESOURCES=os.path.join(self._tmp, "user"))
            r = subprocess.run(self._cmd, capture_output=True, text=True, env=env, timeout=900,
                               preexec_fn=(lambda: os.nice(nice)) if nice and hasattr(os, "nice") else None)
            if r.returncode != 0 or not os.path.exists(os.path.join(out, "info.json")):
                tail = (r.stderr or r.stdout or "").strip().splitlines()[-5:]
                raise RuntimeError("baking the world with Cycles failed: " + " | ".join(tail))
            self.cache.parent.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(self.cache, ignore_errors=True)
            shutil.copytree(out, self.cache)
        finally:
            self.discard()

    def discard(self):
        """Remove the temporary files of a bake that will not run."""
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp, self._cmd = None, None

    def load(self):
        """(equirectangular map (h, w, 3) row 0 = top, Patch or None, azimuth the map is turned by)
        from the cache (the child's arrays: no EXR reader in Blender's process, see _BAKE_SCRIPT)."""
        env_map = np.load(self.cache / "env.npy")
        info = json.loads((self.cache / "info.json").read_text())
        patch = None
        if info.get("patch"):
            patch = Patch(np.load(self.cache / "patch.npy"), np.array(info["matrix"], np.float64), float(info["fov"]))
        return env_map, patch, float(info.get("azimuth", 0.0))


def bake_world(world, frame, width=1024, height=512, samples=8, patch_res=96, patch_fov=3.0, cache_dir=None):
    """(equirectangular radiance map (h, w, 3) row 0 = top, Patch or None, seconds, cached,
    azimuth the map is turned by) of `world` as rendered by Cycles.

    Runs Blender in a child process (a render cannot start inside a render); the result is
    cached under `cache_dir` by what the map depends on (world_key.py: the frame only for an
    animated world)."""
    import time
    t0 = time.perf_counter()
    job = BakeJob(world, frame, width, height, samples, patch_res, patch_fov, cache_dir)
    cached = job.cached
    job.run()
    env_map, patch, azimuth = job.load()
    return env_map, patch, time.perf_counter() - t0, cached, azimuth


def pixel_directions(h, w, azimuth=0.0):
    """Unit direction (h, w, 3) and solid angle (h,) of each pixel of a map turned by `azimuth`."""
    v = 1.0 - (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    el = (v - 0.5) * math.pi
    phi = 2.0 * math.pi * (0.5 - u) + azimuth
    ce = np.cos(el)[:, None]
    d = np.stack([ce * np.cos(phi)[None, :], ce * np.sin(phi)[None, :],
                  np.broadcast_to(np.sin(el)[:, None], (h, w))], axis=-1)
    # Exact solid angle of a latitude band pixel: (2 pi / w) * (sin el_top - sin el_bottom).
    top = (0.5 - np.arange(h) / h) * math.pi
    bottom = (0.5 - (np.arange(h) + 1) / h) * math.pi
    omega = (2.0 * math.pi / w) * (np.sin(top) - np.sin(bottom))
    return d, omega


def lookup(env_map, directions, azimuth=0.0):
    """Bilinear radiance of the map (turned by `azimuth`) along unit directions (wraps in longitude)."""
    h, w, _ = env_map.shape
    d = np.asarray(directions, np.float64)
    u = 0.5 - (np.arctan2(d[:, 1], d[:, 0]) - azimuth) / (2 * math.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 2], -1, 1)) / math.pi
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    xa, xb = np.mod(x0, w), np.mod(x0 + 1, w)
    ya, yb = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    m = env_map
    out = ((1 - fx) * (1 - fy) * m[ya, xa] + fx * (1 - fy) * m[ya, xb] + (1 - fx) * fy * m[yb, xa]
           + fx * fy * m[yb, xb])
    return out.astype(np.float32)


def median_cut(env_map, n, dirs=None, omega=None, azimuth=0.0):
    """Split the map into `n` (a power of two) regions of equal power; per region the
    power-weighted mean direction and the irradiance it carries (RGB, W/m^2 at normal
    incidence). Level-synchronous: every level splits all regions at once (numpy).

    Without `dirs`/`omega` the map is equirectangular (turned by `azimuth`); otherwise they give
    each pixel's direction (h, w, 3) and solid angle (h, w) (a perspective patch)."""
    h, w, _ = env_map.shape
    equirect = dirs is None
    if equirect:
        dirs, omega = pixel_directions(h, w, azimuth)
        omega = np.broadcast_to(omega[:, None], (h, w))
    rad = np.maximum(env_map.astype(np.float64), 0.0)
    flux = rad * omega[:, :, None]  # irradiance contribution of each pixel, RGB
    weight = flux.sum(-1)  # scalar power (sum of channels, as the core clusters)
    # Summed-area tables with a zero border: S[r, c] = sum of weight[:r, :c].
    sat = np.zeros((h + 1, w + 1))
    sat[1:, 1:] = weight.cumsum(0).cumsum(1)

    def area_sum(r0, r1, c0, c1):
        return sat[r1, c1] - sat[r0, c1] - sat[r1, c0] + sat[r0, c0]

    regions = np.array([[0, h, 0, w]], np.int64)  # r0, r1, c0, c1 (half-open); index = label
    lab = np.zeros((h, w), np.int64)  # region of each pixel
    rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing='ij')
    levels = int(round(math.log2(max(1, n))))
    for _ in range(levels):
        r0, r1, c0, c1 = regions.T
        # Split across the longer side, measuring width on the sphere (cos of latitude).
        if equirect:
            mid_lat = (0.5 - (r0 + r1) / (2.0 * h)) * math.pi
            wide = (c1 - c0) * np.cos(mid_lat) * 2.0 >= (r1 - r0)  # columns span 2 pi, rows pi
        else:
            wide = (c1 - c0) >= (r1 - r0)
        can_c, can_r = (c1 - c0) >= 2, (r1 - r0) >= 2
        split_c = (wide & can_c) | (~can_r & can_c)
        ok = np.where(split_c, can_c, can_r)
        total = area_sum(r0, r1, c0, c1)
        # Binary search of the cut that halves the power (vectorised over regions).
        lo = np.where(split_c, c0 + 1, r0 + 1)
        hi = np.where(split_c, c1 - 1, r1 - 1)
        for _ in range(int(math.ceil(math.log2(max(w, h)))) + 1):
            active = lo <= hi
            midp = np.where(active, (lo + hi) // 2, lo)
            part = np.where(split_c, area_sum(r0, r1, c0, np.clip(midp, c0, c1)),
                            area_sum(r0, np.clip(midp, r0, r1), c0, c1))
            go_right = part < 0.5 * total
            lo = np.where(active & go_right, midp + 1, lo)
            hi = np.where(active & ~go_right, midp - 1, hi)
        cut = np.clip(lo, np.where(split_c, c0 + 1, r0 + 1), np.maximum(np.where(split_c, c1 - 1, r1 - 1),
                                                                       np.where(split_c, c0 + 1, r0 + 1)))
        k = len(regions)
        a_reg, b_reg = regions.copy(), regions.copy()
        sc_ok, sr_ok = split_c & ok, ~split_c & ok
        a_reg[sc_ok, 3] = b_reg[sc_ok, 2] = cut[sc_ok]
        a_reg[sr_ok, 1] = b_reg[sr_ok, 0] = cut[sr_ok]
        b_reg[~ok] = 0  # no second half: an empty region keeps the numbering simple
        # Pixels on the far side of their region's cut move to the region's second half.
        along = np.where(split_c[lab], cols, rows)
        lab = np.where(ok[lab] & (along >= cut[lab]), lab + k, lab)
        regions = np.concatenate([a_reg, b_reg])
    # Per region: irradiance (sum of flux) and power-weighted mean direction.
    k = len(regions)
    irr = np.stack([np.bincount(lab.ravel(), flux[..., c].ravel(), minlength=k) for c in range(3)], 1)
    wsum = np.bincount(lab.ravel(), weight.ravel(), minlength=k)
    dsum = np.stack([np.bincount(lab.ravel(), (dirs[..., c] * weight).ravel(), minlength=k) for c in range(3)], 1)
    # Regions without power (black parts of the map) keep their geometric centre.
    centre = np.stack([np.bincount(lab.ravel(), dirs[..., c].ravel(), minlength=k) for c in range(3)], 1)
    d = np.where((wsum > 0)[:, None], dsum, centre)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    keep = irr.sum(1) > 0
    return d[keep], irr[keep]


def directional_lights(directions, irradiance, cast_shadow=True, label='WORLD', sources=1, name="the world"):
    n = len(directions)
    return LightExport(
        kind=np.full(n, DIRECTIONAL, np.uint8),
        position=np.ascontiguousarray(directions, np.float32),
        normal=np.zeros((n, 3), np.float32),
        intensity=np.ascontiguousarray(irradiance, np.float32),
        spot_cos_half=np.full(n, NO_SPOT_COS, np.float32),
        spot_smooth_inv=np.full(n, NO_SPOT_SMOOTH, np.float32),
        cast_shadow=np.full(n, bool(cast_shadow)),
        counts={label: (sources, n)},
        source=np.zeros(n, np.int32),
        source_names=[name],
    )


def linked_from(sock):
    """(node, output socket) feeding the input `sock` through any reroutes, or None when unlinked."""
    if not sock.is_linked:
        return None
    link = sock.links[0]
    while link.from_node.bl_idname == 'NodeReroute' and link.from_node.inputs[0].is_linked:
        link = link.from_node.inputs[0].links[0]
    return link.from_node, link.from_socket


def texel_azimuth(world, width):
    """The azimuth (radians) to turn a map `width` pixels wide by so that its pixel centres fall on
    the texel centres of the world's Environment Texture (module docstring), or 0 where no turn
    can: more than one image, a width that is not a multiple of the image's, or a vector that is
    not the view direction turned about Z (a Mapping node of rotation (0, 0, z), scale x = y > 0,
    no location for the Point and Texture types, from Texture Coordinate's Generated output or
    nothing). The turn is taken modulo a map pixel: a whole pixel is only a relabelling."""
    tree = compat.shader_tree(world)
    if tree is None:
        return 0.0
    envs = [n for n in tree.nodes if n.bl_idname == 'ShaderNodeTexEnvironment' and getattr(n, "image", None)]
    if len(envs) != 1 or envs[0].projection != 'EQUIRECTANGULAR':
        return 0.0
    env = envs[0]
    img_w = int(env.image.size[0])
    if img_w <= 0 or width <= 0 or width % img_w:
        return 0.0
    turn = 0.0  # the texture's azimuth minus the view direction's
    src = linked_from(env.inputs['Vector'])
    if src is not None:
        mapping = src[0]
        if mapping.bl_idname != 'ShaderNodeMapping' or mapping.vector_type not in ('POINT', 'VECTOR', 'TEXTURE') \
                or any(s.is_linked for s in mapping.inputs if s.name != 'Vector'):
            return 0.0
        rx, ry, rz = mapping.inputs['Rotation'].default_value[:3]
        sx, sy = mapping.inputs['Scale'].default_value[:2]
        loc = mapping.inputs['Location'].default_value[:3] if 'Location' in mapping.inputs else (0.0, 0.0, 0.0)
        if rx != 0.0 or ry != 0.0 or not (sx == sy and sx > 0.0) or not math.isfinite(rz) \
                or (mapping.vector_type != 'VECTOR' and any(v != 0.0 for v in loc)):
            return 0.0
        src = linked_from(mapping.inputs['Vector'])
        if src is None or not (src[0].bl_idname == 'ShaderNodeTexCoord' and src[1].identifier == 'Generated'):
            return 0.0
        # Point and Vector turn the vector by +z; Texture is their inverse.
        turn = -rz if mapping.vector_type == 'TEXTURE' else rz
    # Texel 0's centre, seen from the world, against map pixel 0's on Blender's grid.
    step = 2.0 * math.pi / width
    delta = 2.0 * math.pi * (0.5 / width - 0.5 / img_w) - turn
    delta = math.remainder(delta, step)
    return 0.0 if abs(delta) < 1e-12 else delta


def uses_environment_texture(world):
    """Whether the world's node graph has an Environment Texture with an image (its map is then
    point-sampled at the image's texels, see _BAKE_SCRIPT)."""
    tree = compat.shader_tree(world)
    return tree is not None and any(n.bl_idname == 'ShaderNodeTexEnvironment'
                                    and getattr(n, "image", None) is not None for n in tree.nodes)


#: Widest map a world is baked into (an 8K HDRI keeps its resolution).
MAX_BAKE_WIDTH = 8192


def environment_width(world, width):
    """The width to bake a world at: at least `width`, and the full width of the widest
    Environment Texture image it uses (the visible background keeps the image's resolution)."""
    tree = compat.shader_tree(world)
    widest = 0
    if tree is not None:
        for node in tree.nodes:
            img = getattr(node, "image", None) if node.bl_idname == 'ShaderNodeTexEnvironment' else None
            if img is not None and img.size[0] > 0:
                widest = max(widest, int(img.size[0]))
    return int(min(MAX_BAKE_WIDTH, max(width, widest)))


def export_world(world, frame, n_lights, bake_width=1024, cache_dir=None, bake=None):
    """(WorldExport, LightExport of its directional lights).

    `bake(world, frame, width, height, cache_dir=...)` evaluates a world that is not constant into
    its map, as `bake_world` does (the default: Cycles in a child process); thumbnails and the
    viewport's first image pass an in-process stand-in."""
    kind, constant, what = classify(world)
    if kind == 'BLACK':
        we = WorldExport('BLACK', description=what, name=getattr(world, "name", ""))
        if "not a number" in what:
            we.warnings.append(f"world '{world.name}': {what}")
        return we, LightExport.empty()
    n = 1 << max(0, int(round(math.log2(max(1, n_lights)))))
    if kind == 'CONSTANT':
        d = fibonacci_sphere(n)
        irr = np.broadcast_to(constant * (4.0 * math.pi / n), (n, 3))
        return (WorldExport('CONSTANT', constant=np.asarray(constant, np.float32), description=what, name=world.name),
                directional_lights(d, irr, name=f"world '{world.name}'"))
    bake_width = environment_width(world, bake_width)
    env, patch, secs, cached, azimuth = (bake or bake_world)(world, frame, bake_width, bake_width // 2,
                                                             cache_dir=cache_dir)
    return map_world(env, patch, n_lights, what, bake_width, world.name, secs, cached, azimuth)


def map_world(env, patch, n_lights, what, bake_width, world_name, secs=0.0, cached=False, azimuth=0.0):
    """(WorldExport, LightExport) of a world evaluated into the equirectangular map `env` (turned by
    `azimuth`, and the zoomed `patch` of its hot spot, or None). No bpy: the viewport runs it on its
    bake thread."""
    n = 1 << max(0, int(round(math.log2(max(1, n_lights)))))
    # A node graph can evaluate to NaN or infinity somewhere (a division, a NaN input): no light there.
    env = np.nan_to_num(env, nan=0.0, posinf=0.0, neginf=0.0)
    if patch is not None:
        patch.radiance = np.nan_to_num(patch.radiance, nan=0.0, posinf=0.0, neginf=0.0)
    note = ""
    if patch is None:
        d, irr = median_cut(env, n, azimuth=azimuth)
    else:
        # The hot spot comes from the zoomed render; the map loses what the patch covers.
        pdirs, pomega = patch.directions_and_solid_angles()
        dirs, _ = pixel_directions(*env.shape[:2], azimuth)
        coarse = np.where(patch.covers(dirs)[..., None], 0.0, env)
        n_patch = max(16, n // 8)
        d1, i1 = median_cut(coarse, max(1, n - n_patch), azimuth=azimuth)
        d2, i2 = median_cut(patch.radiance, n_patch, pdirs, pomega)
        d, irr = np.concatenate([d1, d2]), np.concatenate([i1, i2])
        note = f", its hot spot (a sun) from a {math.degrees(patch.fov):.0f} degree zoomed render"
    we = WorldExport('MAP', env_map=env, description=what, bake_seconds=secs, cached=cached, name=world_name,
                     patch=patch, azimuth=float(azimuth),
                     warnings=[f"world ({what}) evaluated by Cycles into a {bake_width}x{bake_width // 2} "
                               f"equirectangular map{note}, split into {len(d)} directional lights"])
    return we, directional_lights(d, irr, name=f"world '{world_name}'")
