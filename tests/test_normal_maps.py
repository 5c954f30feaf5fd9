"""Normal maps and bump maps through the installed add-on against Cycles (direct light, a point
light at a low angle so that the bent normals change the image a lot, pixel centres).

Normal Map node (tangent space: a plane whose UVs are turned and mirrored, so that the MikkTSpace
tangent and bitangent sign matter, and a smooth UV sphere) and Bump node (height from an image,
Invert, Strength, chained after a normal map) on Diffuse, Principled and Glossy BSDFs. The
sphere lit from the side checks the shadow terminator: a bent normal must not light the sphere's
back, and diffuse light fades towards the terminator as Cycles' bump shadowing term makes it.
Without the maps the images differ from Cycles by 10-60% (measured by the first test's control);
with them: image mean within 1.5%, 90th percentile of the per-pixel relative error below 5%
(pixels above 5% of the mean; Cycles 64 samples, noise-free for a point light at pixel centres
except for the bump's finite differences)."""
import bpy
import numpy as np
import pytest
import scenes as S

RES = (48, 36)
WAVES = 3  # bumps per UV unit


def _height(n=64):
    """A smooth bumpy height field on [0,1)^2 (tileable), and its derivatives."""
    t = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(t, t)
    k = 2 * np.pi * WAVES
    h = 0.5 + 0.25 * np.sin(k * u) * np.sin(k * v)
    hu = 0.25 * k * np.cos(k * u) * np.sin(k * v)
    hv = 0.25 * k * np.sin(k * u) * np.cos(k * v)
    return h, hu, hv


def _float_image(name, rgb, non_color=True):
    h, w, _ = rgb.shape
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    px = np.ones((h, w, 4), np.float32)
    px[..., :3] = rgb
    img.pixels.foreach_set(px.ravel())
    img.pack()
    if non_color:
        img.colorspace_settings.name = 'Non-Color'
    return img


def normal_image(strength=0.08):
    _, hu, hv = _height()
    n = np.stack([-strength * hu, -strength * hv, np.ones_like(hu)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return _float_image("NormalMap", 0.5 * (n + 1.0))


def height_image():
    h, _, _ = _height()
    return _float_image("Height", np.repeat(h[..., None], 3, -1))


def material(name, bsdf='DIFFUSE', normal_map=False, bump=None, strength=1.0):
    """A BSDF with a Normal Map (Image Texture) and/or a Bump (height Image Texture) on Normal."""
    m = bpy.data.materials.new(name)
    nt = S.blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    if bsdf == 'DIFFUSE':
        b = nt.nodes.new('ShaderNodeBsdfDiffuse')
        b.inputs['Color'].default_value = (0.8, 0.7, 0.5, 1.0)
    elif bsdf == 'GLOSSY':
        b = nt.nodes.new('ShaderNodeBsdfGlossy')
        b.inputs['Color'].default_value = (0.8, 0.7, 0.5, 1.0)
        b.inputs['Roughness'].default_value = 0.4
        # Single-scatter GGX: the core's multiple-scattering approximation alone differs from Cycles
        # by 3-4% at grazing angles on this sphere, with or without a map.
        b.distribution = 'GGX'
    else:
        b = nt.nodes.new('ShaderNodeBsdfPrincipled')
        b.inputs['Base Color'].default_value = (0.8, 0.4, 0.3, 1.0)
        b.inputs['Roughness'].default_value = 0.5
    normal = None
    if normal_map:
        tex = nt.nodes.new('ShaderNodeTexImage')
        tex.image = bpy.data.images.get("NormalMap") or normal_image()
        nm = nt.nodes.new('ShaderNodeNormalMap')
        nm.inputs['Strength'].default_value = strength
        nt.links.new(tex.outputs['Color'], nm.inputs['Color'])
        normal = nm.outputs['Normal']
    if bump is not None:
        tex = nt.nodes.new('ShaderNodeTexImage')
        tex.image = bpy.data.images.get("Height") or height_image()
        bn = nt.nodes.new('ShaderNodeBump')
        bn.inputs['Distance'].default_value = bump.get("distance", 0.05)
        bn.inputs['Strength'].default_value = bump.get("strength", 1.0)
        bn.invert = bump.get("invert", False)
        nt.links.new(tex.outputs['Color'], bn.inputs['Height'])
        if normal is not None:
            nt.links.new(normal, bn.inputs['Normal'])
        normal = bn.outputs['Normal']
    if normal is not None:
        nt.links.new(normal, b.inputs['Normal'])
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(b.outputs[0], out.inputs['Surface'])
    return m


def plane_with_uvs(mat, layout):
    """A 4 m plane whose UVs are the identity, turned 90 degrees or mirrored."""
    ob = S.add_plane(4.0, mat)
    uv = ob.data.uv_layers.new(name="UVMap")
    corners = {"identity": ((0, 0), (1, 0), (1, 1), (0, 1)), "turned": ((1, 0), (1, 1), (0, 1), (0, 0)),
               "mirrored": ((1, 0), (0, 0), (0, 1), (1, 1))}[layout]
    for loop, c in zip(uv.data, corners):
        loop.uv = (c[0] * 2.0, c[1] * 2.0)  # two repeats of the map
    return ob


def plane_scene(make_mat, layout="identity"):
    sc = S.new_scene(RES)
    plane_with_uvs(make_mat(), layout)
    S.add_light('POINT', (2.5, -1.0, 1.2), 800.0)
    S.add_camera((0.0, -2.6, 3.0), (0.0, 0.0, 0.0), lens=30.0)
    return sc


def sphere_scene(make_mat):
    sc = S.new_scene(RES)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.9, location=(0, 0, 0.9), segments=48, ring_count=24)
    bpy.ops.object.shade_smooth()
    bpy.context.object.data.materials.append(make_mat())
    # From the side and a little in front: the terminator crosses the sphere's visible half.
    S.add_light('POINT', (3.5, -1.2, 1.4), 2500.0)
    S.add_camera((0.0, -4.0, 1.6), (0.0, 0.0, 0.8), lens=40.0)
    return sc


def errors(ours, ref):
    """(mean ratio, p90 of the per-pixel relative error) over the mapped surface (the background
    is black)."""
    seen = (ref.max(-1) > 0) | (ours.max(-1) > 0)
    o, r = ours[seen], ref[seen]
    m = r.mean()
    rel = np.abs(o - r) / np.maximum(r, 0.05 * m)
    return o.mean() / m, float(np.percentile(rel, 90))


def compare(sc, mean_tol=0.015, p90_tol=0.05, samples=64):
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    ref = S.rgb(S.render_cycles(sc, samples=samples))
    assert np.isfinite(ours).all()
    ratio, p90 = errors(ours, ref)
    print(f"mean ratio {ratio:.4f}, p90 per-pixel relative error {p90:.4f}")
    return ref, abs(ratio - 1.0) <= mean_tol and p90 < p90_tol, p90


@pytest.mark.parametrize("layout", ["identity", "turned", "mirrored"])
def test_tangent_space_normal_map_on_a_plane(empty_scene, addon, layout):
    ref, ok, p90 = compare(plane_scene(lambda: material("Mapped", normal_map=True), layout))
    assert ok
    assert not addon.engine.LAST_STATS["warnings"], addon.engine.LAST_STATS["warnings"]
    if layout == "identity":
        # The control: the same scene without the map is far from Cycles' image with it.
        flat = S.rgb(S.render_lightcuts(plane_scene(lambda: material("Flat"), layout), 'LIGHTCUTS'))
        ratio, p90_flat = errors(flat, ref)
        print(f"without the map: mean ratio {ratio:.4f}, p90 {p90_flat:.4f}")
        assert p90_flat > 0.1


@pytest.mark.parametrize("bsdf", ["DIFFUSE", "PRINCIPLED", "GLOSSY"])
def test_normal_map_on_a_smooth_sphere_with_the_terminator(empty_scene, addon, bsdf):
    _ref, ok, _p90 = compare(sphere_scene(lambda: material("Mapped", bsdf, normal_map=True, strength=1.0)))
    assert ok


@pytest.mark.parametrize("bump", [dict(), dict(invert=True), dict(strength=0.5, distance=0.1)])
def test_bump_map_on_a_plane(empty_scene, addon, bump):
    _ref, ok, _p90 = compare(plane_scene(lambda: material("Bumped", bump=bump), "turned"))
    assert ok


def test_bump_after_a_normal_map_on_a_sphere(empty_scene, addon):
    _ref, ok, _p90 = compare(sphere_scene(lambda: material("Both", 'PRINCIPLED', normal_map=True,
                                                                  bump=dict(distance=0.02))))
    assert ok


def test_unsupported_normal_inputs_are_named(empty_scene, addon):
    def make():
        m = material("Procedural")
        nt = m.node_tree
        bsdf = next(n for n in nt.nodes if n.bl_idname == 'ShaderNodeBsdfDiffuse')
        bn = nt.nodes.new('ShaderNodeBump')
        nt.links.new(nt.nodes.new('ShaderNodeTexNoise').outputs['Fac'], bn.inputs['Height'])
        nt.links.new(bn.outputs['Normal'], bsdf.inputs['Normal'])
        return m
    S.render_lightcuts(plane_scene(make), 'LIGHTCUTS')
    assert ("material 'Procedural': bump Height linked to 'ShaderNodeTexNoise' is not simulated"
            in addon.engine.LAST_STATS["warnings"])
