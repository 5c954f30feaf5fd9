"""The core's glossy BRDFs (lightcuts_core.eval_brdf) against Cycles.

A plane tilted by 0.5 rad about X, seen by an orthographic camera straight down (so the
view direction wo = +Z at every pixel), lit by one point light of radius 0: each pixel
centre's position, normal, wo and wi are known analytically, and Cycles' direct-light
pixel value must equal eval_brdf(wo, wi, n) * I / d^2, I = P / (4 pi). A point light is
sampled deterministically, so a few samples per pixel suffice. Principled (roughness 0.1,
0.3, 0.7; metallic 0 and 1; Multiscatter GGX, Blender's default) and Glossy BSDF (GGX and
Multiscatter GGX)."""
import math

import bpy
import numpy as np
import pytest
import scenes

RES = 40
ORTHO = 4.0
TILT = 0.5
LIGHT = np.array([0.4, 0.9, 2.0])
POWER = 300.0
BASE = (0.8, 0.5, 0.3)


def _core():
    import lightcuts_core
    return lightcuts_core


def _geometry():
    """Pixel centres (top row first) on the tilted plane: p, n, wo, wi, d^2."""
    u = ((np.arange(RES) + 0.5) / RES - 0.5) * ORTHO
    x, y = np.meshgrid(u, -u)                      # top row = +y
    n = np.array([0.0, -math.sin(TILT), math.cos(TILT)])
    z = -(n[0] * x + n[1] * y) / n[2]
    p = np.stack([x, y, z], -1).reshape(-1, 3)
    d = LIGHT[None, :] - p
    d2 = (d * d).sum(1)
    wi = d / np.sqrt(d2)[:, None]
    N = np.repeat(n[None, :], len(p), 0)
    wo = np.repeat(np.array([[0.0, 0.0, 1.0]]), len(p), 0)
    return p, N, wo, wi, d2


def _scene(make_material):
    sc = scenes.new_scene((RES, RES))
    mat = bpy.data.materials.new("M")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    bsdf = make_material(nt)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(bsdf.outputs[0], out.inputs['Surface'])
    scenes.add_plane(20.0, mat).rotation_euler = (TILT, 0.0, 0.0)
    scenes.add_light('POINT', tuple(LIGHT), POWER, shadow_soft_size=0.0)
    scenes.add_camera((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), ortho_scale=ORTHO)
    return sc


def _compare(make_material, kind, params):
    sc = _scene(make_material)
    img = scenes.rgb(scenes.render_cycles(sc, samples=4)).reshape(-1, 3).astype(np.float64)
    p, N, wo, wi, d2 = _geometry()
    k = np.full(len(p), kind, np.uint8)
    prm = np.repeat(np.asarray(params, np.float32)[None, :], len(p), 0)
    f = _core().eval_brdf(k, prm, wo.astype(np.float32), wi.astype(np.float32), N.astype(np.float32))
    want = f.astype(np.float64) * (POWER / (4 * math.pi)) / d2[:, None]
    lum_w, lum_g = want.sum(1), img.sum(1)
    mean_err = abs(lum_g.mean() / lum_w.mean() - 1)
    hi = lum_w > 0.1 * lum_w.max()
    hi_err = abs(lum_g[hi].sum() / lum_w[hi].sum() - 1)
    # Per-pixel, away from the steepest part of the highlight edge (pixel footprint).
    ok = lum_w > 0.02 * lum_w.max()
    pix = np.median(np.abs(lum_g[ok] / lum_w[ok] - 1))
    return mean_err, hi_err, pix, int(hi.sum())


def principled(r, metallic):
    def make(nt):
        b = nt.nodes.new('ShaderNodeBsdfPrincipled')
        b.inputs['Base Color'].default_value = (*BASE, 1.0)
        b.inputs['Roughness'].default_value = r
        b.inputs['Metallic'].default_value = metallic
        return b
    # Defaults: Specular IOR Level 0.5, IOR 1.5 (5.0 default 1.5), Specular Tint white.
    return make, 1, [*BASE, metallic, r, 0.5, 1.5, 1.0, 1.0, 1.0, 1.0]


def glossy(r, distribution):
    def make(nt):
        b = nt.nodes.new('ShaderNodeBsdfGlossy')
        b.distribution = distribution
        b.inputs['Color'].default_value = (*BASE, 1.0)
        b.inputs['Roughness'].default_value = r
        return b
    return make, 2, [*BASE, r, 1.0 if distribution == 'MULTI_GGX' else 0.0, 0, 0, 0, 0, 0, 0]


# Measured with bpy 5.0.1: mean and highlight (pixels above 10% of the peak) within 0.3%
# for every case, median per-pixel within 0.25%; the tolerance is 1%.
MEAN_TOL, HIGHLIGHT_TOL = 0.01, 0.01


@pytest.mark.parametrize("r", [0.1, 0.3, 0.7])
@pytest.mark.parametrize("metallic", [0.0, 1.0])
def test_principled_matches_cycles(empty_scene, r, metallic):
    make, kind, params = principled(r, metallic)
    mean_err, hi_err, pix, nhi = _compare(make, kind, params)
    print(f"principled r={r} metallic={metallic}: mean {mean_err:.4f}, highlight {hi_err:.4f} "
          f"({nhi} px), median pixel {pix:.4f}")
    assert nhi >= 3
    assert mean_err < MEAN_TOL and hi_err < HIGHLIGHT_TOL, (mean_err, hi_err)


@pytest.mark.parametrize("distribution", ['GGX', 'MULTI_GGX'])
def test_glossy_matches_cycles(empty_scene, distribution):
    make, kind, params = glossy(0.3, distribution)
    mean_err, hi_err, pix, nhi = _compare(make, kind, params)
    print(f"glossy {distribution}: mean {mean_err:.4f}, highlight {hi_err:.4f} ({nhi} px), median pixel {pix:.4f}")
    assert mean_err < MEAN_TOL and hi_err < HIGHLIGHT_TOL, (mean_err, hi_err)


def test_eval_brdf_validates(addon):
    core = _core()
    one = np.array([[0, 0, 1]], np.float32)
    prm = np.zeros((1, 11), np.float32)
    prm[0, :3] = 0.5
    prm[0, 4] = 0.3
    prm[0, 6] = 1.5
    v = core.eval_brdf(np.array([1], np.uint8), prm, one, one, one)
    assert v.shape == (1, 3) and np.all(v > 0)
    bad = prm.copy()
    bad[0, 4] = np.nan
    with pytest.raises(ValueError):
        core.eval_brdf(np.array([1], np.uint8), bad, one, one, one)
    with pytest.raises(ValueError):
        core.eval_brdf(np.array([9], np.uint8), prm, one, one, one)
    with pytest.raises(ValueError):
        core.eval_brdf(np.array([1], np.uint8), prm[:, :5], one, one, one)
