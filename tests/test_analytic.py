"""Analytic ground truth through the whole engine: an orthographic camera looks straight
down at a diffuse plane, so every pixel centre is a known point of the plane."""
import math

import numpy as np
import scenes as S

ALBEDO = 0.6
SIZE = 4.0  # ortho scale = plane region seen


def ortho_plane_scene(res=32):
    sc = S.new_scene((res, res))
    S.add_plane(20.0, S.diffuse_material("Grey", (ALBEDO,) * 3))
    S.add_camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), ortho_scale=SIZE)
    return sc


def pixel_centres(res):
    """World (x, y) of each pixel centre, top row first (EXR order)."""
    c = (np.arange(res) + 0.5) / res * SIZE - SIZE / 2
    x, y = np.meshgrid(c, c[::-1])
    return x, y


def test_point_light_irradiance_at_known_distance_and_angle(empty_scene):
    res, h, x0, power = 32, 1.5, 0.7, 120.0
    sc = ortho_plane_scene(res)
    S.add_light('POINT', (x0, 0.0, h), power, shadow_soft_size=0.0)
    img = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    x, y = pixel_centres(res)
    r2 = (x - x0) ** 2 + y ** 2 + h * h
    intensity = power / (4 * math.pi)
    expect = ALBEDO / math.pi * intensity * (h / np.sqrt(r2)) / r2
    np.testing.assert_allclose(img[..., 0], expect, rtol=2e-4)


def test_sun_at_known_angle(empty_scene):
    res, strength, tilt = 16, 4.0, math.radians(35)
    sc = ortho_plane_scene(res)
    S.add_light('SUN', (0, 0, 3), strength, rotation=(tilt, 0, 0), angle=0.0)
    img = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    np.testing.assert_allclose(img, ALBEDO / math.pi * strength * math.cos(tilt), rtol=1e-5)


def test_area_light_on_axis_matches_the_closed_form(empty_scene):
    """Irradiance under the centre of a square Lambertian emitter of side a at height h:
    E = 4 L [ (a/2)/sqrt(h^2+(a/2)^2) * atan((a/2)/sqrt(h^2+(a/2)^2)) ] (unit-square form factor)."""
    res, h, a, power = 8, 1.0, 0.8, 50.0
    sc = ortho_plane_scene(res)
    sc.camera.data.ortho_scale = 0.02  # all pixels at the centre
    S.add_light('AREA', (0.0, 0.0, h), power, shape='SQUARE', size=a)
    sc.lightcuts.area_light_samples = 4096
    img = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    L = power / (math.pi * a * a)
    s = a / 2
    q = math.sqrt(h * h + s * s)
    # Form factor of a square (side 2s, centred above at height h) to a point: 4 * corner patch.
    ff = 4 * (1 / (2 * math.pi)) * (s / q * math.atan(s / q) + s / q * math.atan(s / q))
    expect = ALBEDO / math.pi * L * math.pi * ff
    np.testing.assert_allclose(img[..., 0].mean(), expect, rtol=2e-3)
