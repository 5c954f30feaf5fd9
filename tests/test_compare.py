"""Lightcuts against Cycles (the lightcuts_addon/compare package, the command and the operator).

Metrics are checked against numpy written independently here; the command runs on a sample
scene at low resolution and must write every artefact; a light 10% too bright in the
Lightcuts render must be flagged by the comparison."""
import json
import os
import pathlib
import subprocess
import sys
import types

import bpy
import numpy as np
import pytest
import scenes

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def cmp(addon):
    """The installed add-on's compare package: its metrics, images and cycles modules."""
    import importlib
    mods = [importlib.import_module(f"{addon.__name__}.compare.{m}") for m in ("metrics", "images", "cycles")]
    return types.SimpleNamespace(metrics=mods[0], images=mods[1], cycles=mods[2])


def _images(seed=3, shape=(24, 32, 3)):
    rng = np.random.default_rng(seed)
    ref = rng.uniform(0.0, 2.0, shape)           # HDR-ish values
    img = ref * 1.05 + rng.normal(0.0, 0.05, shape)
    return np.maximum(img, 0.0), ref


def test_metrics_agree_with_numpy(cmp):
    img, ref = _images()
    d = (img - ref).ravel()
    n = d.size
    assert cmp.metrics.rmse(img, ref) == pytest.approx(np.linalg.norm(d) / np.sqrt(n), rel=1e-12)
    mean_ref = ref.sum() / n
    assert cmp.metrics.relative_rmse(img, ref) == pytest.approx(np.linalg.norm(d) / np.sqrt(n) / mean_ref, rel=1e-12)
    assert cmp.metrics.relative_mean_error(img, ref) == pytest.approx(img.sum() / ref.sum() - 1.0, rel=1e-12)
    assert cmp.metrics.relative_mean_abs_error(img, ref) == pytest.approx(np.abs(d).sum() / ref.sum(), rel=1e-12)
    # p99 of the per-pixel relative error of the channel mean, written as a sort.
    a, b = img.mean(axis=2).ravel(), ref.mean(axis=2).ravel()
    rel = np.sort(np.abs(a - b) / np.maximum(b, 0.01 * b.mean()))
    k = 0.99 * (len(rel) - 1)
    lo = int(np.floor(k))
    expect = rel[lo] + (k - lo) * (rel[min(lo + 1, len(rel) - 1)] - rel[lo])
    assert cmp.metrics.p99_relative_error(img, ref) == pytest.approx(expect, rel=1e-12)
    # Known exact cases.
    assert cmp.metrics.rmse(ref, ref) == 0.0
    assert cmp.metrics.relative_mean_error(ref * 1.1, ref) == pytest.approx(0.1, rel=1e-12)
    assert cmp.metrics.rmse(np.full((4, 4, 3), 3.0), np.full((4, 4, 3), 1.0)) == pytest.approx(2.0)
    m = cmp.metrics.image_metrics(ref * 1.1, ref, with_flip=False)
    assert not m["mean_matches"] and cmp.metrics.image_metrics(ref * 1.005, ref, False)["mean_matches"]


def test_flip_wraps_flip_evaluator(cmp):
    flip_evaluator = pytest.importorskip("flip_evaluator")
    img, ref = _images()
    mean, fmap = cmp.metrics.flip_hdr(img, ref)
    _, direct, _ = flip_evaluator.evaluate(ref.astype(np.float32), img.astype(np.float32), "HDR")
    assert mean == pytest.approx(direct, rel=1e-6)
    assert fmap.shape == ref.shape and 0.0 <= fmap.min() and fmap.max() <= 1.0
    assert cmp.metrics.flip_hdr(ref, ref)[0] == pytest.approx(0.0, abs=1e-7)
    small = cmp.metrics.flip_hdr(ref * 1.02, ref)[0]
    large = cmp.metrics.flip_hdr(ref * 1.3, ref)[0]
    assert 0.0 < small < large
    assert cmp.metrics.flip_hdr(np.zeros((4, 4, 3)), np.zeros((4, 4, 3)))[0] == 0.0


def test_images(cmp, tmp_path):
    mpimg = pytest.importorskip("matplotlib.image")  # an independent PNG decoder
    assert cmp.images.srgb_encode(np.array([0.0, 0.0031308, 0.5, 1.0, 2.0])) == pytest.approx(
        [0.0, 0.0404500, 0.7353570, 1.0, 1.0], abs=1e-6)
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (7, 5, 3), dtype=np.uint8)
    cmp.images.write_png(tmp_path / "a.png", rgb)
    back = mpimg.imread(str(tmp_path / "a.png"))
    assert back.shape == (7, 5, 3) and np.array_equal(np.round(back * 255).astype(np.uint8), rgb)
    cmp.images.write_png(tmp_path / "g.png", np.linspace(0, 1, 12).reshape(3, 4))
    assert mpimg.imread(str(tmp_path / "g.png")).shape == (3, 4)
    fc = cmp.images.false_colour(np.array([[0.0, 5.0, 10.0, 20.0]]), vmax=10.0)
    assert np.allclose(fc[0, 0], 0) and np.allclose(fc[0, 2], fc[0, 3]) and fc[0, 2].min() > 0.6
    ref = np.full((2, 2, 3), 0.5)
    d1 = cmp.images.difference_image(ref + 0.01, ref)
    d16 = cmp.images.difference_image(ref + 0.01, ref, 16.0)
    assert np.allclose(d1, cmp.images.srgb_encode(0.01)) and np.allclose(d16, cmp.images.srgb_encode(0.16))


def test_cycles_timing_fit(cmp):
    t = cmp.cycles.CyclesTiming()
    for s in (1, 4, 64):
        t.add(s, 0.3 + 0.01 * s)
    a, b = t.fit()
    assert a == pytest.approx(0.3) and b == pytest.approx(0.01)
    assert t.samples_for(1.3) == 100 and t.samples_for(0.1) == 1


EXPECTED = ["cycles_reference.exr", "cycles_reference.png", "lightcuts.exr", "lightcuts.png",
            "cycles_equal_time.exr", "cycles_equal_time.png", "diff_lightcuts.png", "diff_lightcuts_x16.png",
            "diff_cycles_equal_time.png", "diff_cycles_equal_time_x16.png", "flip_lightcuts.png",
            "flip_cycles_equal_time.png", "shadow_rays.png", "shadow_rays_scale.png", "sweep.png",
            "report.md", "report.json"]


def test_command_writes_every_artefact(tmp_path):
    out = tmp_path / "cmp"
    tmp = tmp_path / "tmp"  # the command's temporary folder: it must leave none of its own there
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("BLENDER_USER_RESOURCES", "LIGHTCUTS_COMPARE_CHILD")}
    env["TMPDIR"] = str(tmp)
    r = subprocess.run([sys.executable, "-m", "lightcuts_addon.compare", "sample_blends/cornell_box.blend",
                        "--percent", "12", "--reference-samples", "32", "--sweep", "--sweep-ratios", "0.02,0.1",
                        "--sweep-samples", "1,4", "--out", str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "[compare" in r.stdout and "100.0%" in r.stdout  # progress lines
    # The private user folder with the installed extension (~85 MB) and the work folder are gone.
    left = [p.name for p in tmp.iterdir() if p.name.startswith(("lightcuts-", "lc-compare-"))]
    assert not left, left
    for f in EXPECTED:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    rep = json.loads((out / "report.json").read_text())
    assert rep["resolution"] == [30, 30] and rep["faithful"] and rep["issues"] == []
    assert rep["cycles_reference"]["samples"] == 32
    lc, eq = rep["lightcuts"], rep["cycles_equal_time"]
    for key in ("rmse", "relative_rmse", "relative_mean_error", "flip"):
        assert np.isfinite(lc["metrics"][key]) and np.isfinite(eq["metrics"][key])
    assert lc["wall_seconds"] > 0 and lc["shadow_rays_per_pixel"] > 0 and eq["samples"] >= 1
    assert {row["engine"] for row in rep["sweep"]} == {"lightcuts", "cycles"} and len(rep["sweep"]) == 4
    md = (out / "report.md").read_text()
    assert "direct light only" in md and "diff_lightcuts_x16.png" in md and "sweep.png" in md
    # The metrics in the report are those of the EXRs written next to it.
    from exr_io import read_exr
    ref = read_exr(out / "cycles_reference.exr")["Combined"][..., :3]
    img = read_exr(out / "lightcuts.exr")["Combined"][..., :3]
    assert lc["metrics"]["rmse"] == pytest.approx(float(np.sqrt(np.mean((img - ref) ** 2))), rel=1e-9)


def _light_scene():
    sc = scenes.plane_scene(res=(40, 30))
    light = scenes.add_light('POINT', (0.5, -0.5, 2.5), 300.0, shadow_soft_size=0.0)
    scenes.add_light('SPOT', (-1.5, 1.0, 2.0), 500.0, rotation=(0.3, -0.4, 0.0), shadow_soft_size=0.0)
    return sc, light


def test_perturbed_light_is_detected(cmp, tmp_path):
    sc, light = _light_scene()
    ref, _ = cmp.cycles.render_cycles(sc, 64, 0, tmp_path / "ref.exr")
    ok, _, _ = cmp.cycles.render_lightcuts(sc, tmp_path / "lc.exr", integrator='POINTS_REFERENCE')
    light.data.energy *= 1.1
    bad, _, _ = cmp.cycles.render_lightcuts(sc, tmp_path / "lc_bad.exr", integrator='POINTS_REFERENCE')
    m_ok = cmp.metrics.image_metrics(ok["Combined"][..., :3], ref)
    m_bad = cmp.metrics.image_metrics(bad["Combined"][..., :3], ref)
    assert m_ok["mean_matches"], m_ok
    assert not m_bad["mean_matches"], m_bad
    assert 0.03 < m_bad["relative_mean_error"] < 0.1  # one of two lights 10% brighter
    assert m_bad["rmse"] > 2 * m_ok["rmse"]
    if m_ok["flip"] is not None:
        assert m_bad["flip"] > m_ok["flip"]


def test_operator_names_unsupported_material(cmp, tmp_path):
    sc, _ = _light_scene()
    shiny = bpy.data.materials.new("Shiny")
    if shiny.node_tree is None:
        shiny.use_nodes = True
    nt = shiny.node_tree
    nt.nodes.clear()
    em = nt.nodes.new('ShaderNodeBsdfToon')  # a shader Lightcuts replaces (grey diffuse)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(em.outputs[0], out.inputs['Surface'])
    scenes.add_box("Lamp", (0.3, 0.3, 0.3), (-0.8, -0.3, 0.15), shiny)
    sc.render.engine = 'LIGHTCUTS'
    before = (sc.render.engine, sc.world, sc.render.filepath)
    r = bpy.ops.lightcuts.compare_cycles(directory=str(tmp_path), reference_samples=32, equal_time=True)
    assert r == {'FINISHED'}
    assert (sc.render.engine, sc.world, sc.render.filepath) == before  # the scene is left as it was
    rep = json.loads(next(tmp_path.glob("*/report.json")).read_text())
    assert not rep["faithful"]
    assert any("Shiny" in i for i in rep["issues"]), rep["issues"]
    assert "Not a faithful comparison" in next(tmp_path.glob("*/report.md")).read_text()


def test_world_kept_only_when_lightcuts_simulates_it(cmp):
    sc = scenes.new_scene()
    world = sc.world
    assert cmp.cycles.world_for_cycles(sc, {"world": {"kind": "CONSTANT"}}) == (world, None)
    assert cmp.cycles.world_for_cycles(sc, {"world": {"kind": "MAP"}}) == (world, None)
    assert cmp.cycles.world_for_cycles(sc, {"world": {"kind": "BLACK"}}) == (None, None)
    w, issue = cmp.cycles.world_for_cycles(sc, {"world": {"kind": "SKIPPED", "description": "disabled"}})
    assert w is None and world.name in issue


def test_cycles_gets_the_bounces_lightcuts_simulated(cmp, empty_scene):
    sc = empty_scene
    cmp.cycles.configure_cycles(sc, 4, 0, None, bounces=0)
    assert sc.cycles.max_bounces == 0 and sc.cycles.diffuse_bounces == 0 and sc.cycles.glossy_bounces == 0
    cmp.cycles.configure_cycles(sc, 4, 0, None, bounces=3)
    assert sc.cycles.max_bounces == 3 and sc.cycles.diffuse_bounces == 3
    # The glossy receivers of VPL light: one glossy bounce at the camera ray's first hit.
    assert sc.cycles.glossy_bounces == 1 and sc.cycles.transmission_bounces == 0
    assert sc.cycles.sample_clamp_indirect == 0.0  # Cycles' default clamp would bias the reference


def test_reference_noise_is_measured_and_taken_out(cmp):
    """Two Monte Carlo references of known noise: the estimate recovers the variance of the
    N-sample one from its difference to an M-sample one, and the corrected error of an image
    against the noisy reference is its error against the truth."""
    rng = np.random.default_rng(7)
    truth = rng.uniform(0.5, 1.5, (64, 64, 3))
    sigma1 = 0.4  # noise of one sample
    n_ref, m_other = 1024, 64
    ref = truth + rng.normal(0.0, sigma1 / np.sqrt(n_ref), truth.shape)
    other = truth + rng.normal(0.0, sigma1 / np.sqrt(m_other), truth.shape)
    var = cmp.metrics.reference_noise_variance(ref, other, n_ref, m_other)
    assert var == pytest.approx(sigma1 ** 2 / n_ref, rel=0.05)
    img = truth * 1.03  # 3% too bright, noise-free
    want = np.sqrt(np.mean((img - truth) ** 2)) / truth.mean()
    got = cmp.metrics.relative_rmse_corrected(img, ref, var)
    assert got == pytest.approx(want, rel=0.02)
    assert cmp.metrics.relative_rmse(img, ref) > got  # uncorrected, the reference's noise adds in


def test_compare_job_steps_between_renders_and_cancels(addon, tmp_path, monkeypatch):
    """The operator's modal job: one step per timer event (a render or two), progress rising,
    the report at the end; cancelled, it restores the scene and removes its work folder."""
    import importlib
    import tempfile
    ops = importlib.import_module(addon.__name__ + ".operators")
    run = importlib.import_module(addon.__name__ + ".compare.run")
    made = []
    real = tempfile.mkdtemp

    def mkdtemp(*a, **k):
        made.append(real(*a, **k))
        return made[-1]
    monkeypatch.setattr(run.tempfile, "mkdtemp", mkdtemp)
    sc, _ = _light_scene()
    sc.render.resolution_percentage = 50
    sc.render.engine = 'LIGHTCUTS'
    before = (sc.render.engine, sc.cycles.samples, sc.render.filepath, sc.lightcuts.error_ratio)
    opts = run.Options(out_dir=str(tmp_path / "full"), reference_samples=16, equal_time=False)
    job = ops.CompareJob(sc, opts)
    assert ops.CompareJob.current is job
    fractions = []
    while job.step():
        fractions.append(job.fraction)
    assert job.error is None and job.report is not None and ops.CompareJob.current is None
    assert len(fractions) >= 4 and fractions == sorted(fractions)
    assert (tmp_path / "full" / "report.md").is_file()
    assert before == (sc.render.engine, sc.cycles.samples, sc.render.filepath, sc.lightcuts.error_ratio)
    job = ops.CompareJob(sc, run.Options(out_dir=str(tmp_path / "cancelled"), reference_samples=16))
    assert job.step() and job.step()  # warm-up and probes done, the reference not yet rendered
    job.cancel()
    assert job.error == "cancelled" and ops.CompareJob.current is None
    assert before == (sc.render.engine, sc.cycles.samples, sc.render.filepath, sc.lightcuts.error_ratio)
    assert not (tmp_path / "cancelled" / "cycles_reference.exr").exists()
    assert len(made) == 2 and not any(os.path.exists(d) for d in made)


def test_cycles_pixel_filter_is_the_truth_asked_for(cmp, empty_scene):
    """The truth of a 1-sample render is the pixel centre, of a render with more samples the
    pixel's area; asked explicitly it does not depend on the scene's own Lightcuts samples
    (the validation suite judges 1-sample and default renders of one scene)."""
    sc = empty_scene
    sc.lightcuts.samples = 128
    cmp.cycles.configure_cycles(sc, 4, 0, None, pixel_filter='POINT')
    # not a Box: Cycles renders any Box filter 1 pixel wide
    assert sc.cycles.pixel_filter_type != 'BOX' and sc.cycles.filter_width == pytest.approx(0.01)
    sc.lightcuts.samples = 1
    cmp.cycles.configure_cycles(sc, 4, 0, None, pixel_filter='BOX')
    assert sc.cycles.pixel_filter_type == 'BOX' and sc.cycles.filter_width == pytest.approx(1.0)
    cmp.cycles.configure_cycles(sc, 4, 0, None)
    assert sc.cycles.filter_width == pytest.approx(0.01)  # from the scene's samples
    sc.lightcuts.samples = 16
    cmp.cycles.configure_cycles(sc, 4, 0, None)
    assert sc.cycles.filter_width == pytest.approx(1.0)
    with pytest.raises(ValueError, match="pixel_filter"):
        cmp.cycles.configure_cycles(sc, 4, 0, None, pixel_filter='GAUSSIAN')
