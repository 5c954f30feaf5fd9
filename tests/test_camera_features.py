"""Depth of field and stereo views through the installed add-on against Cycles.

Depth of field: three boxes at 2, 4 and 8 m, focus on the middle one (by distance and by focus
object), 35 mm at f/0.05 (a blur of several pixels at 40x30), round and 6-bladed apertures.
Lightcuts takes 64 eye samples per pixel (jittered in the pixel and on the lens), Cycles 1024
with a 1-pixel box filter. Tolerances:
image mean within 1%; the mean absolute difference over 2x2 blocks (which averages the lens
noise) within 2% of the image mean, where the pinhole render is at least 4x farther.

Stereo: both eyes of an off-axis, toe-in and parallel pair against Cycles' eyes (point light,
pixel centres): each eye within 0.5% per pixel (p99), and the eyes differ from each other."""
import pathlib
import tempfile

import bpy
import numpy as np
import pytest
import scenes as S

RES = (40, 30)


def dof_scene(focus_object=False, blades=0):
    sc = S.new_scene(RES)
    S.add_plane(30.0, S.diffuse_material("Floor", (0.6, 0.6, 0.6)))
    cols = [(0.8, 0.2, 0.1), (0.2, 0.8, 0.2), (0.2, 0.3, 0.9)]
    boxes = [S.add_box(f"Box{k}", (0.5, 0.5, 1.0), (0.5 * (k - 1), 2.0 * 2 ** k - 4.0, 0.5),
                       S.diffuse_material(f"C{k}", c)) for k, c in enumerate(cols)]
    S.add_light('SUN', (0, 0, 5), 3.0, rotation=(0.5, 0.3, 0.0))
    cam = S.add_camera((0.0, -4.0, 0.8), (0.0, 0.0, 0.5), lens=35.0)
    dof = cam.data.dof
    dof.use_dof = True
    dof.aperture_fstop = 0.05  # a 70 cm aperture: blur of several pixels at this resolution
    dof.aperture_blades = blades
    dof.aperture_rotation = 0.3
    if focus_object:
        dof.focus_object = boxes[1]
    else:
        dof.focus_distance = 4.0
    return sc, cam


def _blocks(a):
    h, w = a.shape[0] // 2 * 2, a.shape[1] // 2 * 2
    return a[:h, :w].reshape(h // 2, 2, w // 2, 2, -1).mean((1, 3))


def _cycles_box(sc, samples):
    S.render_cycles_settings(sc, samples=samples)
    sc.cycles.pixel_filter_type = 'BOX'
    sc.cycles.filter_width = 1.0  # Lightcuts' jittered strata, box filtered
    return S.rgb(S.render_to_exr(sc))


@pytest.mark.parametrize("focus_object,blades", [(False, 0), (True, 0), (False, 6)])
def test_depth_of_field_as_cycles(empty_scene, addon, focus_object, blades):
    sc, cam = dof_scene(focus_object, blades)
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', samples=64))
    ref = _cycles_box(sc, 1024)
    cam.data.dof.use_dof = False
    pinhole = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', samples=64))
    m = ref.mean()
    err = np.abs(_blocks(ours) - _blocks(ref)).mean() / m
    err_pin = np.abs(_blocks(pinhole) - _blocks(ref)).mean() / m
    print(f"mean ratio {ours.mean() / m:.4f}, block error {err:.4f} (pinhole {err_pin:.4f})")
    np.testing.assert_allclose(ours.mean(), m, rtol=0.01)
    assert err < 0.02
    assert err_pin > 4 * err


def test_reconstruction_cuts_with_depth_of_field(empty_scene, addon):
    """Many eye samples per pixel: reconstruction cuts shade them from block corners, with fewer
    shadow rays per eye sample than a lightcut each, and the image of lightcuts."""
    sc, _cam = dof_scene()
    S.add_light('AREA', (1.0, -1.0, 3.0), 300.0, size=1.0)  # many point lights: cuts have work to do
    light = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', samples=16))
    rays_lc = addon.engine.LAST_STATS["shadow_rays"]
    recon = S.rgb(S.render_lightcuts(sc, 'RECONSTRUCTION', samples=16))
    rays_rc = addon.engine.LAST_STATS["shadow_rays"]
    m = light.mean()
    err = np.abs(_blocks(recon) - _blocks(light)).mean() / m
    print(f"shadow rays: lightcuts {rays_lc}, reconstruction {rays_rc}; block difference {err:.4f}")
    np.testing.assert_allclose(recon.mean(), m, rtol=0.02)
    assert err < 0.03
    assert rays_rc < 0.7 * rays_lc


def _render_views(sc, engine):
    """(left, right) Combined of a stereo render, written as one EXR per view."""
    sc.render.engine = engine
    path = pathlib.Path(tempfile.mkdtemp(prefix="lc-stereo-")) / "render.exr"
    S.blender_env.compat.set_file_format(sc.render.image_settings, 'OPEN_EXR_MULTILAYER')
    sc.render.image_settings.color_depth = '32'
    sc.render.image_settings.views_format = 'INDIVIDUAL'
    sc.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    files = {p.stem.rsplit("_", 1)[-1]: p for p in path.parent.glob("*.exr")}
    assert set(files) == {"L", "R"}, sorted(files)
    return tuple(S.read_exr(files[k])["Combined"][..., :3] for k in ("L", "R"))


@pytest.mark.parametrize("mode", ['OFFAXIS', 'TOE', 'PARALLEL'])
def test_stereo_views_as_cycles(empty_scene, addon, mode):
    sc = S.plane_scene(res=RES)
    S.add_light('POINT', (0.5, -0.5, 2.5), 200.0)
    cam = sc.camera
    cam.data.stereo.convergence_mode = mode
    cam.data.stereo.interocular_distance = 0.3
    cam.data.stereo.convergence_distance = 4.0
    cam.data.stereo.pivot = 'CENTER'  # both eyes off the camera
    sc.render.use_multiview = True
    sc.render.views_format = 'STEREO_3D'
    sc.lightcuts.integrator = 'LIGHTCUTS'
    ours = _render_views(sc, 'LIGHTCUTS')
    S.render_cycles_settings(sc, samples=16)
    ref = _render_views(sc, 'CYCLES')
    for eye, o, r in zip("LR", ours, ref):
        rel = np.abs(o - r) / np.maximum(r, 0.05 * r.mean())
        print(f"{mode} {eye}: mean ratio {o.mean() / r.mean():.4f}, p99 {np.percentile(rel, 99):.4f}")
        assert np.percentile(rel, 99) < 0.005
    assert np.abs(ours[0] - ours[1]).mean() > 0.05 * ours[0].mean()  # two different eyes


def test_depth_of_field_with_adaptive_sampling_as_cycles(empty_scene, addon):
    """Adaptive passes add samples to a pixel at any count: the lens samples then come from a
    hash per (pixel, sample index) (lens.progressive_lens_samples), unbiased against Cycles."""
    sc, _cam = dof_scene()
    ours = S.rgb(S.render_lightcuts(sc, 'STOCHASTIC', samples=64, adaptive_threshold=0.02, adaptive_min_samples=8))
    assert addon.engine.LAST_STATS["samples_per_pixel"] == 64
    ref = _cycles_box(sc, 1024)
    m = ref.mean()
    err = np.abs(_blocks(ours) - _blocks(ref)).mean() / m
    print(f"mean ratio {ours.mean() / m:.4f}, block error {err:.4f}")
    np.testing.assert_allclose(ours.mean(), m, rtol=0.01)
    assert err < 0.03


def test_progressive_lens_samples_are_uniform_and_per_sample():
    from lightcuts_addon.export.lens import progressive_lens_samples
    pix = np.repeat(np.arange(500, dtype=np.uint64), 40)
    smp = np.tile(np.arange(40, dtype=np.uint32), 500)
    a = progressive_lens_samples(pix, smp, 3)
    assert a.shape == (20000, 2) and (a >= 0).all() and (a < 1).all()
    np.testing.assert_array_equal(a, progressive_lens_samples(pix, smp, 3))  # deterministic
    assert not np.array_equal(a, progressive_lens_samples(pix, smp, 4))  # per seed
    # Uniform in each coordinate (chi-square over 10 bins, 9 dof: 99.9% below 27.9) and
    # uncorrelated between the two.
    for d in range(2):
        counts = np.bincount((a[:, d] * 10).astype(int), minlength=10)
        assert ((counts - 2000.0) ** 2 / 2000.0).sum() < 27.9
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.03
