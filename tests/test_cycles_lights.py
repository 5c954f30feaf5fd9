"""Each Blender light type on a diffuse plane (with an occluding box) against Cycles,
rendered inside the test: same camera, pixel centres, direct light only.

Stated tolerances (measured margins in the README): image mean within 1% of Cycles
(the issue asks 2%); per pixel, the 99th percentile of the relative error below 3%
(area lights; Cycles' own noise at 256 spp is ~0.2% RMS, our 256-point discretisation
of the penumbra the rest) and 1% for lights that both render without noise."""
import math

import numpy as np
import pytest
import scenes as S

CASES = {
    "point": (dict(ltype='POINT', location=(0.5, -0.5, 2.0), energy=200.0, shadow_soft_size=0.0), 0.01),
    "point_radius": (dict(ltype='POINT', location=(0.5, -0.5, 2.0), energy=200.0, shadow_soft_size=0.05), 0.03),
    "spot_blend": (dict(ltype='SPOT', location=(-0.5, -0.8, 2.5), energy=400.0, rotation=(0.3, 0, 0.2),
                        spot_size=math.radians(70), spot_blend=0.4, shadow_soft_size=0.0), 0.01),
    "spot_hard": (dict(ltype='SPOT', location=(-0.5, -0.8, 2.5), energy=400.0, rotation=(0.3, 0, 0.2),
                       spot_size=math.radians(60), spot_blend=0.0, shadow_soft_size=0.0), 0.01),
    "area_square": (dict(ltype='AREA', location=(0, 0, 2.0), energy=150.0, shape='SQUARE', size=1.0), 0.03),
    "area_rectangle": (dict(ltype='AREA', location=(0, 0, 2.0), energy=150.0, rotation=(0.3, 0, 0),
                            shape='RECTANGLE', size=1.2, size_y=0.5), 0.03),
    "area_disk": (dict(ltype='AREA', location=(0, 0, 2.0), energy=150.0, shape='DISK', size=1.0), 0.03),
    "area_ellipse": (dict(ltype='AREA', location=(0, 0, 2.0), energy=150.0, shape='ELLIPSE', size=1.2,
                          size_y=0.6), 0.03),
    "area_not_normalized": (dict(ltype='AREA', location=(0, 0, 2.0), energy=40.0, shape='SQUARE', size=0.7,
                                 normalize=False), 0.03),
    "sun": (dict(ltype='SUN', location=(0, 0, 5), energy=3.0, rotation=(0.5, 0, 0.3), angle=0.0), 0.01),
    "sun_angle": (dict(ltype='SUN', location=(0, 0, 5), energy=3.0, rotation=(0.5, 0, 0.3),
                       angle=math.radians(5)), 0.03),
    "coloured_exposed": (dict(ltype='POINT', location=(0.5, -0.5, 2.0), energy=50.0, color=(1.0, 0.5, 0.2),
                              exposure=1.5, shadow_soft_size=0.0), 0.01),
}


def relative_error(ours, ref):
    """Per-pixel |ours - ref| / ref on the channel mean, floored at 2% of the image mean
    so that black shadow pixels do not divide by zero."""
    a, b = ours.mean(-1), ref.mean(-1)
    return np.abs(a - b) / np.maximum(b, 0.02 * b.mean())


@pytest.mark.parametrize("name", sorted(CASES))
def test_light_type_matches_cycles(empty_scene, name):
    light, p99_tol = CASES[name]
    sc = S.plane_scene()
    S.add_light(**light)
    sc.lightcuts.area_light_samples = 256
    sc.lightcuts.soft_light_samples = 64
    ours = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    ref = S.rgb(S.render_cycles(sc, samples=256))
    assert np.isfinite(ours).all()
    assert ref.mean() > 0.01, "test scene must be lit"
    # Mean per channel within 1%.
    np.testing.assert_allclose(ours.mean((0, 1)), ref.mean((0, 1)), rtol=0.01)
    rel = relative_error(ours, ref)
    assert np.percentile(rel, 99) < p99_tol, f"p99 relative error {np.percentile(rel, 99):.4f}"
    # The occluder's shadow is where Cycles has it: no light leaks, no acne on the plane.
    dark_ref = ref.mean(-1) < 0.02 * ref.mean()
    if dark_ref.any():
        assert ours.mean(-1)[dark_ref].max() < 0.05 * ref.mean()


def test_cornell_box_direct_light_matches_cycles(addon):
    import blender_env
    import bpy
    bpy.ops.wm.open_mainfile(filepath=str(blender_env.ROOT / "sample_blends" / "cornell_box.blend"))
    blender_env.install_extension()
    sc = bpy.context.scene
    sc.render.resolution_x = sc.render.resolution_y = 64
    ours = S.rgb(S.render_lightcuts(S.one_sample(sc), 'POINTS_REFERENCE'))
    ref = S.rgb(S.render_cycles(sc, samples=512))
    np.testing.assert_allclose(ours.mean((0, 1)), ref.mean((0, 1)), rtol=0.01)
    rel = relative_error(ours, ref)
    # Edges of the soft shadows carry Cycles' noise at 512 spp and our point discretisation.
    assert np.percentile(rel, 95) < 0.03, np.percentile(rel, 95)
    assert np.percentile(rel, 99) < 0.08, np.percentile(rel, 99)
