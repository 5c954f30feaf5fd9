"""Colour management: image textures are converted into the scene's working space with
OpenColorIO and Blender's own configuration (export/colour.py), as Cycles converts them, in
Linear Rec.709 and (Blender 5.0's per-file working space) ACEScg, against Cycles renders of the
same scene. A textured plane lit by a sun straight above is noise-free in both engines."""
import importlib

import bpy
import numpy as np
import pytest
import scenes as S

SPACES = ["Linear Rec.709", "ACEScg"]


def set_working_space(name):
    if not hasattr(bpy.data, "colorspace"):
        if name != "Linear Rec.709":
            pytest.skip("no per-file working space before Blender 5.0")
        return
    if bpy.data.colorspace.working_space != name:
        bpy.ops.wm.set_working_color_space(working_space=name, convert_colors=False)


def image_material(name, img, shader='ShaderNodeBsdfDiffuse'):
    """A material whose `shader` (Diffuse BSDF or Emission) takes its colour from image `img`."""
    mat = bpy.data.materials.new(name)
    nt = S.blender_env.compat.ensure_shader_tree(mat)
    nt.nodes.clear()
    tex = nt.nodes.new('ShaderNodeTexImage')
    tex.image, tex.interpolation = img, 'Linear'
    node = nt.nodes.new(shader)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(tex.outputs["Color"], node.inputs["Color"])
    nt.links.new(node.outputs[0], out.inputs["Surface"])
    return mat, node


def textured_plane(rgb, colourspace, space="Linear Rec.709"):
    sc = S.new_scene(res=(12, 12))  # a new file: set its working space afterwards
    set_working_space(space)
    img = bpy.data.images.new("Tex", 4, 4)  # a byte image: values stored encoded in its colour space
    img.colorspace_settings.name = colourspace
    img.pixels.foreach_set(np.tile(np.array([*rgb, 1.0], np.float32), 16))
    img.pack()
    S.add_plane(4.0, image_material("Textured", img)[0])
    S.add_light('SUN', (0, 0, 5), 3.0)
    cam = S.add_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = 2.0
    return sc


@pytest.fixture
def restore_working_space():
    yield
    set_working_space("Linear Rec.709")


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("rgb,colourspace", [((1.0, 0.0, 0.0), "sRGB"), ((0.2, 0.6, 0.9), "sRGB"),
                                             ((0.4, 0.5, 0.3), "Linear Rec.2020"), ((0.3, 0.7, 0.5), "Non-Color")])
def test_textures_in_the_working_space_match_cycles(addon, restore_working_space, space, rgb, colourspace):
    sc = textured_plane(rgb, colourspace, space)
    ours = S.rgb(S.render_lightcuts(sc, 'REFERENCE')).reshape(-1, 3).mean(0)
    st = addon.engine.LAST_STATS
    assert not [w for w in st["warnings"] if "colour space" in w or "OpenColorIO" in w], st["warnings"]
    ref = S.rgb(S.render_cycles(sc, samples=16)).reshape(-1, 3).mean(0)
    print(f"{space}, {colourspace} {rgb}: Lightcuts {ours}, Cycles {ref}")
    assert ours == pytest.approx(ref, rel=0.01, abs=2e-3 * ref.max())


def test_srgb_red_in_acescg_is_not_rec709_red(addon, restore_working_space):
    """The issue's case: an sRGB red texture in an ACEScg file has green and blue in ACEScg."""
    S.new_scene()
    set_working_space("ACEScg")
    colour = importlib.import_module(addon.__name__ + ".export.colour")
    out, warn = colour.to_working_space(np.array([[1.0, 0.0, 0.0]], np.float32), "sRGB", "image 'Red'")
    assert warn is None
    # sRGB red in ACEScg (AP1 primaries, D60 white after Bradford adaptation): about (0.613, 0.070, 0.021).
    assert out[0] == pytest.approx([0.6131, 0.0702, 0.0206], abs=2e-3)


def test_without_opencolorio_the_render_says_so(addon, restore_working_space, monkeypatch):
    colour = importlib.import_module(addon.__name__ + ".export.colour")
    monkeypatch.setattr(colour, "ocio_error", lambda: "OpenColorIO (PyOpenColorIO) is not available (test)")
    sc = textured_plane((1.0, 0.0, 0.0), "sRGB", "ACEScg")
    S.render_lightcuts(sc, 'REFERENCE')
    warns = addon.engine.LAST_STATS["warnings"]
    assert any("image 'Tex'" in w and "OpenColorIO" in w and "ACEScg" in w for w in warns), warns


@pytest.mark.parametrize("space", SPACES)
def test_byte_textures_interpolate_as_cycles_per_pixel(addon, restore_working_space, space):
    """Cycles keeps an 8-bit sRGB image of a Rec.709 file sRGB-encoded, interpolates the
    encoded values and decodes the result (NODE_IMAGE_COMPRESS_AS_SRGB): between a dark and a
    bright texel the pixel is up to a third darker than interpolating decoded texels (found
    looking for the cause of Sponza's 7.8% in `make validate`, which turned out to be two
    silhouette pixels: README). A random high-contrast 16 x 16 texture seen at 2.3
    pixels per texel (every fraction between texel centres), sun straight above: noise-free in
    both engines but for Cycles' sample positions (a few reach 0.1 pixel from the centre even
    at a 0.01-pixel filter: the worst pixels, 5% at 16 samples). In an ACEScg file Cycles
    converts the texels first and interpolates those (measured: the same bounds hold)."""
    sc = S.new_scene(res=(37, 37))
    set_working_space(space)
    rng = np.random.default_rng(5)
    img = bpy.data.images.new("Noise", 16, 16)  # a byte image
    img.colorspace_settings.name = "sRGB"
    px = np.ones((16, 16, 4), np.float32)
    px[..., :3] = rng.choice([0.05, 0.3, 0.7, 0.95], size=(16, 16, 3))
    img.pixels.foreach_set(px.ravel())
    img.pack()
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.context.object.data.materials.append(image_material("Textured", img)[0])
    S.add_light('SUN', (0, 0, 5), 3.0, angle=0.0)
    cam = S.add_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
    cam.data.type, cam.data.ortho_scale = 'ORTHO', 1.6
    ours = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    ref = S.rgb(S.render_cycles(sc, samples=16))
    rel = np.abs(ours - ref) / np.maximum(ref, 0.02 * ref.max())
    p99 = np.percentile(rel, 99)
    print(f"{space}: 99th percentile {p99:.4f}, worst {rel.max():.4f}, mean ratio {ours.mean() / ref.mean():.4f}")
    # Interpolating decoded texels in the Rec.709 file: 99th percentile 3.2, mean ratio 1.29.
    assert p99 < 0.012 and ours.mean() == pytest.approx(ref.mean(), rel=0.003)


def test_light_from_a_byte_textured_emitter_matches_cycles(addon, restore_working_space):
    """The core samples emission textures itself (texture.rs): it must decode sRGB texels after
    interpolation as the exporter does. An emissive plane with the random sRGB texture above,
    facing down over a white floor the camera sees alone (the emitter is behind it)."""
    sc = S.new_scene(res=(32, 32))
    set_working_space("Linear Rec.709")
    rng = np.random.default_rng(7)
    img = bpy.data.images.new("Glow", 8, 8)
    px = np.ones((8, 8, 4), np.float32)
    px[..., :3] = rng.choice([0.05, 0.95], size=(8, 8, 3))
    img.pixels.foreach_set(px.ravel())
    img.pack()
    mat, em = image_material("Glow", img, 'ShaderNodeEmission')
    em.inputs["Strength"].default_value = 20.0
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0, 0, 1.0), rotation=(np.pi, 0, 0))
    bpy.context.object.data.materials.append(mat)
    S.add_plane(6.0, S.diffuse_material("White", (0.8, 0.8, 0.8)))
    S.add_camera((0.0, 0.0, 1.05), (0.0, 0.0, 0.0), lens=20.0)
    ours = S.rgb(S.render_lightcuts(sc, 'REFERENCE', reference_samples=64))
    st = addon.engine.LAST_STATS
    assert st["emitters"] > 0, st["simulated"]
    ref = S.rgb(S.render_cycles(sc, samples=256))
    ratio = ours.reshape(-1, 3).mean(0) / ref.reshape(-1, 3).mean(0)
    print(f"mean ratio per channel {ratio}")
    # Interpolating decoded texels (the core before 2026-12-25): 1.32, 1.38, 1.42.
    assert ratio == pytest.approx(1.0, abs=0.02)
