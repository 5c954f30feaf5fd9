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


def _numpy_rays(cam, rot, eye, frame, size, px, py, offs):
    """Pinhole/orthographic eye rays written out in numpy from Blender's conventions (the view
    frame interpolated, rays from the near to the far clip plane): the ground truth of the core's."""
    tr, br, bl, tl = frame
    u, v = (px + offs[..., 0]) / size[0], (py + offs[..., 1]) / size[1]
    local = bl + u[:, None] * (br - bl) + v[:, None] * (tl - bl)
    fwd = -rot[:, 2]
    near, far = cam.clip_start, cam.clip_end
    if cam.type == 'ORTHO':
        o = np.column_stack([local[:, :2], np.zeros(len(local))]) @ rot.T + eye + fwd * near
        return o, np.tile(fwd, (len(o), 1)), np.full(len(o), far - near)
    d = local @ rot.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    z = d @ fwd
    return eye + d * (near / z)[:, None], d, (far - near) / z


@pytest.mark.parametrize("kind", ["PERSP", "ORTHO"])
def test_eye_rays_follow_the_view_frame_and_the_progressive_positions_their_hash(empty_scene, addon, kind):
    """The core's eye rays (`lightcuts_core.camera_rays`) against numpy from the view frame, for
    a tilted, shifted, scaled camera of either kind; the progressive sub-pixel positions (adaptive
    sampling) against their hash written out in numpy, bit for bit."""
    cam_ob = S.add_camera((1.0, -4.0, 2.0), (0.3, 0.5, 0.2), lens=40.0)
    cam_ob.scale = (2.0, 2.0, 2.0)  # Blender ignores the camera's scale for its rays
    cam = cam_ob.data
    cam.type, cam.shift_x, cam.shift_y, cam.ortho_scale = kind, 0.1, -0.05, 3.0
    cam.clip_start, cam.clip_end = 0.25, 40.0
    sc = empty_scene
    sc.camera = cam_ob
    sc.render.resolution_x, sc.render.resolution_y = 64, 48
    bpy.context.view_layer.update()
    size, region, spp, seed = (64, 48), (8, 4, 20, 10), 3, 11
    m = np.array(cam_ob.matrix_world, np.float64)
    rot = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0, keepdims=True)
    frame = np.array([tuple(v) for v in cam.view_frame(scene=sc)], np.float64)
    pixels = np.arange(region[2] * region[3])
    px = np.repeat((region[0] + pixels % region[2]).astype(np.float64), spp)
    py = np.repeat((region[1] + pixels // region[2]).astype(np.float64), spp)
    camera = addon.export.camera
    for progressive in (False, True):
        got = camera.camera_rays(sc, cam_ob, *size, region, spp=spp, seed=seed, progressive=progressive,
                                 sample_offset=5 if progressive else 0)
        if progressive:
            pid = py.astype(np.uint64) * np.uint64(size[0]) + px.astype(np.uint64)
            assert np.array_equal(got.pixel_id, pid)
            sample = np.tile(np.arange(5, 5 + spp, dtype=np.uint64), len(pixels))
            h = (pid * np.uint64(0x9E3779B97F4A7C15)) ^ np.uint64(seed * 0xD1B54A32D192ED03 % (1 << 64))
            with np.errstate(over='ignore'):
                h ^= h >> np.uint64(29)
                h *= np.uint64(0xBF58476D1CE4E5B9)
                h ^= h >> np.uint64(32)
            shift = np.stack([(h & np.uint64(0xFFFFFFFF)).astype(np.float64), (h >> np.uint64(32)).astype(np.float64)],
                             -1) / 2.0 ** 32
            offs = np.mod(shift + (sample.astype(np.float64)[:, None] + 1.0) * [0.7548776662466927, 0.5698402909980532],
                          1.0)
            assert np.array_equal(got.sample, sample.astype(np.uint32))
        else:
            offs = np.tile(addon.sampling.stratified_offsets(spp, seed), (len(pixels), 1))
        o, d, tfar = _numpy_rays(cam, rot, m[:3, 3], frame, size, px, py, offs)
        assert np.abs(got.origins - o).max() < 1e-5 and np.abs(got.directions - d).max() < 1e-6
        assert np.allclose(got.tfar, tfar, rtol=1e-6)
        assert np.allclose(got.view_z, d @ -rot[:, 2], rtol=1e-6)
    with pytest.raises(ValueError, match="outside the 16 x 12 image"):
        camera.camera_rays(sc, cam_ob, 16, 12, region)
