"""See-through surfaces through the installed add-on against Cycles (direct light, point light,
pixel centres): Principled Alpha (constant and an image's alpha channel), the Transparent BSDF
mixed with a BSDF by a Mix Shader (constant and image factor), a volume-only material's
surface, holdouts (shader and object) and Film > Transparent.

What is compared: eye rays see through the surface with its alpha (the floor behind a leaf's
holes, a coloured floor through a half-transparent pane) and shadow rays pass it with its
transmittance (the leaf's shadow has holes, the pane's shadow is half as dark). With a point
light and pixel centres both engines are nearly deterministic here (measured: image means equal
to 1e-4): tolerances 0.5% on the image mean and 2% on the 90th percentile of the per-pixel
relative error (pixels above 5% of the mean), on RGB and on the alpha channel."""
import bpy
import numpy as np
import pytest
import scenes as S

RES = (40, 30)


def _uv_quad(name, size, z, mat, tilt=0.0):
    h = size / 2
    ob = S.add_mesh(name, [(-h, -h, z), (h, -h, z), (h, h, z), (-h, h, z)], [(0, 1, 2, 3)], mat,
                    rotation=(tilt, 0.0, 0.0))
    uv = ob.data.uv_layers.new(name="UVMap")
    for loop, (a, b) in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = (a, b)
    return ob


def _image(name, values, rgb=(1.0, 1.0, 1.0)):
    """A float RGBA image whose alpha is `values` (h, w), row 0 at the bottom; colour `rgb`."""
    h, w = values.shape
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    px = np.empty((h, w, 4), np.float32)
    px[..., :3] = rgb
    px[..., 3] = values
    img.pixels.foreach_set(px.ravel())
    img.pack()
    return img


def _checker(n=6, lo=0.0, hi=1.0):
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    return np.where((i + j) % 2 == 0, hi, lo).astype(np.float32)


def _tex_node(nt, img):
    t = nt.nodes.new('ShaderNodeTexImage')
    t.image = img
    t.interpolation = 'Closest'  # both engines at the same texel: edges compare pixel for pixel
    return t


def principled_alpha(name, rgb, alpha=1.0, alpha_image=None):
    m = bpy.data.materials.new(name)
    nt = S.blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    p = nt.nodes.new('ShaderNodeBsdfPrincipled')
    p.inputs['Base Color'].default_value = (*rgb, 1.0)
    p.inputs['Roughness'].default_value = 1.0
    p.inputs['Specular IOR Level'].default_value = 0.0
    p.inputs['Alpha'].default_value = alpha
    if alpha_image is not None:
        nt.links.new(_tex_node(nt, alpha_image).outputs['Alpha'], p.inputs['Alpha'])
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(p.outputs[0], out.inputs['Surface'])
    return m


def mixed_transparent(name, rgb, fac, transparent_rgb, fac_image=None, transparent_first=True, holdout=False):
    """Mix Shader(fac, Transparent BSDF (or Holdout), Diffuse) (or the two swapped)."""
    m = bpy.data.materials.new(name)
    nt = S.blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    if holdout:
        tr = nt.nodes.new('ShaderNodeHoldout')
    else:
        tr = nt.nodes.new('ShaderNodeBsdfTransparent')
        tr.inputs['Color'].default_value = (*transparent_rgb, 1.0)
    d = nt.nodes.new('ShaderNodeBsdfDiffuse')
    d.inputs['Color'].default_value = (*rgb, 1.0)
    mix = nt.nodes.new('ShaderNodeMixShader')
    mix.inputs['Fac'].default_value = fac
    if fac_image is not None:
        nt.links.new(_tex_node(nt, fac_image).outputs['Color'], mix.inputs['Fac'])
    a, b = (tr, d) if transparent_first else (d, tr)
    nt.links.new(a.outputs[0], mix.inputs[1])
    nt.links.new(b.outputs[0], mix.inputs[2])
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(mix.outputs[0], out.inputs['Surface'])
    return m


def base_scene(make_top, floor_rgb=(0.8, 0.8, 0.8)):
    """A floor, a 1.4 m quad 0.7 m above it made by `make_top()` (after the scene exists),
    a point light above, a camera looking down at an angle."""
    sc = S.new_scene(RES)
    S.add_plane(8.0, S.diffuse_material("Floor", floor_rgb))
    top = _uv_quad("Top", 1.4, 0.7, make_top(), tilt=0.15)
    S.add_light('POINT', (0.4, -0.3, 3.0), 600.0)
    S.add_camera((0.0, -3.0, 3.4), (0.0, 0.2, 0.3), lens=32.0)
    sc.cycles.transparent_max_bounces = 8
    return sc, top


def render_both(sc, integrator='LIGHTCUTS', samples=64, **kw):
    ours = S.render_lightcuts(sc, integrator, **kw)
    S.render_cycles_settings(sc, samples=samples)
    sc.cycles.transparent_max_bounces = 8
    ref = S.render_to_exr(sc)
    return ours["Combined"], ref["Combined"]


def assert_close(ours, ref, what="Combined RGB", mean_tol=0.005, p90_tol=0.02):
    assert np.isfinite(ours).all()
    m = ref.mean()
    rel = np.abs(ours - ref) / np.maximum(np.abs(ref), 0.05 * m)
    p90 = float(np.percentile(rel, 90))
    print(f"{what}: mean ratio {ours.mean() / m:.4f}, p90 per-pixel relative error {p90:.4f}")
    np.testing.assert_allclose(ours.mean(), m, rtol=mean_tol)
    assert p90 < p90_tol


@pytest.mark.parametrize("case", ["alpha image", "alpha 0.5", "mix transparent", "mix image", "mix swapped"])
def test_see_through_surfaces_against_cycles(empty_scene, addon, case):
    def make():
        if case == "alpha image":
            return principled_alpha("Leaf", (0.2, 0.7, 0.2), alpha_image=_image("Holes", _checker()))
        if case == "alpha 0.5":
            return principled_alpha("Pane", (0.9, 0.3, 0.2), alpha=0.5)
        if case == "mix transparent":
            return mixed_transparent("Tinted", (0.3, 0.3, 0.9), 0.3, (0.7, 0.7, 0.7))
        if case == "mix image":
            return mixed_transparent("Stripes", (0.8, 0.8, 0.2), 0.0, (1.0, 1.0, 1.0),
                                     fac_image=_image("Fac", np.ones((4, 4), np.float32),
                                                      rgb=_checker(4, 0.2, 0.9)[..., None]))
        return mixed_transparent("Swapped", (0.3, 0.9, 0.3), 0.6, (0.9, 0.9, 0.9), transparent_first=False)
    sc, _top = base_scene(make, floor_rgb=(0.9, 0.5, 0.1))
    ours, ref = render_both(sc)
    assert_close(ours[..., :3], ref[..., :3])
    stats = addon.engine.LAST_STATS
    assert not [w for w in stats["warnings"] if "not supported" in w], stats["warnings"]


def test_a_volume_only_material_has_no_surface(empty_scene, addon):
    def make():
        m = bpy.data.materials.new("Fog")
        nt = S.blender_env.compat.ensure_shader_tree(m)
        nt.nodes.clear()
        v = nt.nodes.new('ShaderNodeVolumeAbsorption')
        v.inputs['Density'].default_value = 0.0  # Cycles' volume is then invisible: the surface alone is compared
        out = nt.nodes.new('ShaderNodeOutputMaterial')
        nt.links.new(v.outputs[0], out.inputs['Volume'])
        return m
    sc, _top = base_scene(make)
    ours, ref = render_both(sc)
    assert_close(ours[..., :3], ref[..., :3])
    assert "object 'Top': volume shader of material 'Fog' not simulated" in addon.engine.LAST_STATS["warnings"]


@pytest.mark.parametrize("case", ["holdout shader", "holdout mix", "object holdout", "collection holdout"])
@pytest.mark.parametrize("film_transparent", [False, True])
def test_holdout_and_film_transparent_alpha_as_cycles(empty_scene, addon, case, film_transparent):
    def make():
        if case == "holdout shader":
            m = bpy.data.materials.new("Hold")
            nt = S.blender_env.compat.ensure_shader_tree(m)
            nt.nodes.clear()
            out = nt.nodes.new('ShaderNodeOutputMaterial')
            nt.links.new(nt.nodes.new('ShaderNodeHoldout').outputs[0], out.inputs['Surface'])
            return m
        if case == "holdout mix":
            return mixed_transparent("HalfHold", (0.8, 0.2, 0.2), 0.4, None, holdout=True)
        return S.diffuse_material("Plain", (0.2, 0.2, 0.8))
    sc, top = base_scene(make)
    if case == "object holdout":
        top.is_holdout = True
    if case == "collection holdout":
        coll = bpy.data.collections.new("Masked")
        sc.collection.children.link(coll)
        sc.collection.objects.unlink(top)
        coll.objects.link(top)
        bpy.context.view_layer.layer_collection.children["Masked"].holdout = True
    sc.render.film_transparent = film_transparent
    ours, ref = render_both(sc)
    assert_close(ours[..., :3], ref[..., :3])
    assert_close(ours[..., 3], ref[..., 3], what="alpha")
    if film_transparent or case != "holdout mix":
        assert ref[..., 3].min() < 0.05  # the test sees some alpha 0


def test_film_transparent_through_a_pane(empty_scene, addon):
    """Alpha through a half-transparent pane in front of the background, and of the floor."""
    sc = S.new_scene(RES)
    top = _uv_quad("Top", 2.0, 0.7, principled_alpha("Pane", (0.9, 0.3, 0.2), alpha=0.4), tilt=0.15)
    top.location.z = 0.0
    S.add_light('POINT', (0.4, -0.3, 3.0), 600.0)
    S.add_camera((0.0, -3.0, 3.4), (0.0, 0.2, 0.3), lens=32.0)
    sc.render.film_transparent = True
    sc.cycles.transparent_max_bounces = 8
    ours, ref = render_both(sc)
    assert_close(ours[..., 3], ref[..., 3], what="alpha")
    assert_close(ours[..., :3], ref[..., :3])


def test_reconstruction_cuts_through_see_through_surfaces(empty_scene, addon):
    sc, _top = base_scene(lambda: principled_alpha("Leaf", (0.2, 0.7, 0.2), alpha_image=_image("Holes", _checker())))
    ours, ref = render_both(sc, integrator='RECONSTRUCTION')
    # Reconstruction cuts interpolate between block corners: their own tolerance (measured 0.7%).
    assert_close(ours[..., :3], ref[..., :3], mean_tol=0.02, p90_tol=0.05)


def test_coloured_transparency_is_seen_in_colour_and_its_grey_shadow_named(empty_scene, addon):
    """Eye rays through a coloured Transparent BSDF keep the colour (the pane's pixels match Cycles);
    its shadow is grey (one transmittance per shadow ray), and said so."""
    sc, top = base_scene(lambda: mixed_transparent("Tinted", (0.3, 0.3, 0.9), 0.3, (1.0, 0.6, 0.2)))
    top.visible_shadow = False
    ours, ref = render_both(sc)
    assert_close(ours[..., :3], ref[..., :3])
    assert ("material 'Tinted': its coloured transparency shadows in grey (the colour's mean): shadow rays carry "
            "one transmittance") in addon.engine.LAST_STATS["warnings"]


@pytest.mark.parametrize("rays", ["eye", "shadow"])
def test_transparent_bounces_bound_eye_and_shadow_rays(empty_scene, addon, rays):
    """Five stacked panes, Cycles' Light Paths > Transparent at 2: eye rays (panes that cast no
    shadow) shade three panes and see nothing behind them; shadow rays (panes the camera does not
    see) through more than two panes are blocked. Both as Cycles."""
    sc = S.new_scene(RES)
    S.add_plane(8.0, S.diffuse_material("Floor", (0.8, 0.8, 0.8)))
    pane = principled_alpha("Pane", (0.8, 0.8, 0.8), alpha=0.2)
    for k in range(5):
        ob = _uv_quad(f"Pane{k}", 1.4 - 0.1 * k, 0.4 + 0.15 * k, pane)
        ob.visible_shadow = rays == "shadow"
        ob.visible_camera = rays == "eye"
    S.add_light('POINT', (0.4, -0.3, 3.0), 600.0)
    S.add_camera((0.0, -3.0, 3.4), (0.0, 0.2, 0.3), lens=32.0)
    S.render_cycles_settings(sc, samples=64)
    sc.cycles.transparent_max_bounces = 2
    sc.render.engine = 'LIGHTCUTS'
    ours = S.render_to_exr(sc)["Combined"]
    sc.render.engine = 'CYCLES'
    ref = S.render_to_exr(sc)["Combined"]
    assert_close(ours[..., :3], ref[..., :3], what=f"{rays} rays, 2 transparent bounces")
