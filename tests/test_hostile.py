"""Hostile but realistic scenes (issue 15): each renders in a process of its own
(tests/hostile.py), so that a crash fails its test instead of killing pytest, and is checked
against Cycles rendered the same way, against the REFERENCE integrator, or for the exact
message of a render that must fail. Every pass of every render must be finite."""
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from exr_io import read_exr

HOSTILE = pathlib.Path(__file__).resolve().parent / "hostile.py"


def run(case, engine, tmp_path, **opts):
    """(result dict, passes or None) of rendering `case` with `engine` in a new process."""
    out = tmp_path / f"{case}-{engine}-{'-'.join(f'{k}{v}' for k, v in opts.items())}"
    cmd = [sys.executable, str(HOSTILE), case, engine, str(out)] + [f"{k}={v}" for k, v in opts.items()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-15:])
    assert r.returncode == 0, f"{case} {engine}: the process died with code {r.returncode}:\n{tail}"
    result = json.loads((out / "result.json").read_text())
    result["log"] = r.stdout
    passes = read_exr(out / "render.exr") if (out / "render.exr").exists() else None
    if passes is not None:
        for name, a in passes.items():
            assert np.isfinite(a).all(), f"{case} {engine}: pass {name} holds NaN or Inf"
    return result, passes


def rgb(p):
    return p["Combined"][..., :3]


def assert_like(img, ref, what, mean_tol, px_tol, px_frac):
    """Image means within `mean_tol` (relative), and at least 1 - `px_frac` of the pixels
    that the reference lights within `px_tol` (relative, against the pixel's own value)."""
    m, mr = img.mean(), ref.mean()
    assert abs(m - mr) <= mean_tol * mr, f"{what}: mean {m:.5g} vs {mr:.5g} ({(m / mr - 1) * 100:+.2f}%)"
    lum, lref = img.sum(-1), ref.sum(-1)
    lit = lref > 0.05 * lref.max()
    off = np.abs(lum[lit] - lref[lit]) > px_tol * lref[lit]
    assert off.mean() <= px_frac, f"{what}: {off.mean() * 100:.1f}% of lit pixels off by more than {px_tol:.0%}"


# Cases Cycles renders: Lightcuts must render them too, and look like Cycles.
# (case, mean tolerance, pixel tolerance, fraction of pixels allowed beyond it)
LIKE_CYCLES = [
    ("base", 0.01, 0.05, 0.03),
    ("nan_vertex", 0.01, 0.05, 0.03),
    ("inf_location", 0.01, 0.05, 0.03),
    ("zero_scale_instance", 0.01, 0.05, 0.04),
    ("mirrored", 0.01, 0.05, 0.04),
    ("stray_triangle", 0.01, 0.05, 0.03),
    ("nan_base_colour", 0.01, 0.05, 0.03),
    ("nan_texels", 0.02, 0.05, 0.04),
    ("ior_zero", 0.02, 0.10, 0.05),
    ("sun_zero_scale", 0.01, 0.05, 0.03),
    ("spot_zero_scale", 0.01, 0.05, 0.03),
    ("nan_world_strength", 0.01, 0.05, 0.03),
    ("nan_emission_texels", 0.03, 0.15, 0.08),
    # Approximated geometry (tubes, icospheres): silhouettes differ by a fraction of a pixel.
    ("hair_curves", 0.01, 0.10, 0.06),
    ("point_cloud", 0.02, 0.10, 0.08),
    ("gn_points", 0.01, 0.10, 0.06),
]


@pytest.mark.parametrize("case,mean_tol,px_tol,px_frac", LIKE_CYCLES, ids=[c[0] for c in LIKE_CYCLES])
def test_renders_like_cycles(addon, tmp_path, case, mean_tol, px_tol, px_frac):
    res, lc = run(case, "LIGHTCUTS", tmp_path)
    assert res["status"] == "ok", res.get("message")
    _, cy = run(case, "CYCLES", tmp_path, samples=256)
    assert_like(rgb(lc), rgb(cy), case, mean_tol, px_tol, px_frac)


# Cases that must still render, each with the warning that says what was done.
WARNED = [
    ("nan_vertex", "object 'Broken': 2 face(s) with non-finite"),
    ("inf_location", "object 'Far'"),
    ("nan_texels", "image 'NaNTexels': 9 texel(s) with NaN or infinite values read as 0"),
    ("nan_emission_texels", "image 'NaNEmission': 1 texel(s)"),
    ("sun_zero_scale", "scaled to zero"),
    ("spot_zero_scale", "scaled to zero"),
    ("nan_world_strength", "world 'NaNWorld'"),
    ("emission_overflow", "material 'Blinding': emission 3e+38"),
    ("zero_scale_axis", "object 'Flat': scaled to zero along an axis"),
]


@pytest.mark.parametrize("case,warning", WARNED, ids=[c[0] for c in WARNED])
def test_warning_names_the_culprit(addon, tmp_path, case, warning):
    res, p = run(case, "LIGHTCUTS", tmp_path)
    assert res["status"] == "ok" and p is not None, res.get("message")
    assert any(warning in w for w in res["stats"]["warnings"]), res["stats"]["warnings"]


def test_flattened_object_renders_as_the_plane_it_is(addon, tmp_path):
    """Scaled to 0 along z, a cube is a square: lit, and casting the square's shadow."""
    _, flat = run("zero_scale_axis", "POINTS_REFERENCE", tmp_path)
    _, square = run("zero_scale_axis_equivalent", "POINTS_REFERENCE", tmp_path)
    assert_like(rgb(flat), rgb(square), "flattened cube vs square", 0.002, 0.01, 0.01)


def test_overflowing_emission_poisons_nothing(addon, tmp_path):
    """A 3e38 W/(m^2 sr) lamp: saturated, finite everywhere (checked by `run`), and hidden in a
    box it changes no pixel lit by the other lamp."""
    res, p = run("emission_overflow", "LIGHTCUTS", tmp_path)
    assert res["status"] == "ok"
    assert rgb(p).max() > 1e20
    _, hidden = run("emission_overflow_hidden", "POINTS_REFERENCE", tmp_path)
    _, plain = run("base", "POINTS_REFERENCE", tmp_path)
    visible = rgb(plain).sum(-1) > 0
    # The cover box itself is new in the picture; compare the plane and the box away from it.
    img, ref = rgb(hidden), rgb(plain)
    same = np.abs(img - ref).max(-1) <= 1e-5 * np.maximum(ref.max(-1), 1e-6)
    assert same[visible].mean() > 0.8, same[visible].mean()
    assert np.isfinite(img).all() and img.max() < 1e3


def test_border_of_one_pixel_renders_that_pixel(addon, tmp_path):
    _, full = run("border_1px", "POINTS_REFERENCE", tmp_path, noborder=1)
    _, part = run("border_1px", "POINTS_REFERENCE", tmp_path)
    img, ref = rgb(part), rgb(full)
    lit = np.argwhere(img.sum(-1) > 0)
    assert len(lit) == 1, f"{len(lit)} pixels rendered"
    y, x = lit[0]
    assert (y, x) == (24 - 13, 16), (y, x)  # EXR rows from the top: row 12 from the bottom
    np.testing.assert_array_equal(img[y, x], ref[y, x])


def test_border_edge_rounds_like_blender(addon, tmp_path):
    """Blender computes the border in float32: the row it includes must be rendered."""
    _, full = run("border_float32", "POINTS_REFERENCE", tmp_path, noborder=1)
    res, part = run("border_float32", "POINTS_REFERENCE", tmp_path)
    x0, y0, w, h = res["stats"]["region"]
    assert (y0, h) == (2, 12), res["stats"]["region"]  # float64 arithmetic gives 11 rows
    img, ref = rgb(part), rgb(full)
    rows = slice(24 - (y0 + h), 24 - y0)
    np.testing.assert_array_equal(img[rows, x0:x0 + w], ref[rows, x0:x0 + w])
    mask = np.ones(img.shape[:2], bool)
    mask[rows, x0:x0 + w] = False
    assert not img[mask].any()


@pytest.mark.parametrize("case,options,message", [
    ("negative_power", {}, "light 'Light.001' has negative power (-300 W)"),
    ("base", {"break_core": 1}, "the native core (lightcuts_core) cannot be loaded"),
    ("base", {"inject_bug": 1}, "internal error (ZeroDivisionError: injected)"),
], ids=["negative_power", "core_import_fails", "internal_bug"])
def test_failed_render_says_why_and_writes_no_frame(addon, tmp_path, case, options, message):
    """The render fails (bpy raises, the blender binary reports the error), names the culprit,
    and no frame is written: with EXR output an escaping exception used to crash Blender."""
    res, p = run(case, "LIGHTCUTS", tmp_path, **options)
    assert res["status"] == "error", res
    assert message in res["message"], res["message"]
    assert p is None


@pytest.mark.parametrize("case,reference_case,scale", [
    ("power_tiny", "base", 1e-20 / 800.0), ("power_huge", "base", 1e20 / 800.0),
    ("scene_scale_1e5", "base", 1.0), ("scene_scale_1e_4", "base", 1.0),
])
def test_scale_invariance(addon, tmp_path, case, reference_case, scale):
    _, p = run(case, "LIGHTCUTS", tmp_path)
    _, ref = run(reference_case, "LIGHTCUTS", tmp_path)
    img, r = rgb(p) / scale, rgb(ref)
    np.testing.assert_allclose(img, r, rtol=2e-3, atol=1e-6 * r.max())


def test_coincident_lights_sum_exactly(addon, tmp_path):
    _, lc = run("coincident_lights", "LIGHTCUTS", tmp_path)
    _, one = run("base", "POINTS_REFERENCE", tmp_path)  # one light of the same total power (800 W)
    np.testing.assert_allclose(rgb(lc), rgb(one), rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("case", ["degenerate_mesh", "many_lights", "million_triangles"])
def test_big_and_broken_scenes_render(addon, tmp_path, case):
    res, p = run(case, "LIGHTCUTS", tmp_path)
    assert res["status"] == "ok", res.get("message")
    assert rgb(p).mean() > 0.05


def test_million_vpls_render(addon, tmp_path):
    # A point light over a plane: about a quarter of its photons hit the scene.
    res, p = run("base", "LIGHTCUTS", tmp_path, indirect_bounces=1, vpl_count=4_000_000)
    assert res["status"] == "ok", res.get("message")
    assert res["stats"]["vpls"] > 900_000
    assert p["LC Indirect"].mean() > 0


def test_deterministic_across_processes_threads_and_frames(addon, tmp_path):
    _, a = run("base", "LIGHTCUTS", tmp_path, indirect_bounces=1, vpl_count=5000)
    _, b = run("base", "LIGHTCUTS", tmp_path, indirect_bounces=1, vpl_count=5000, threads=1)
    _, c = run("base", "LIGHTCUTS", tmp_path, indirect_bounces=1, vpl_count=5000, frame=7)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        np.testing.assert_array_equal(a[name], c[name], err_msg=name)
