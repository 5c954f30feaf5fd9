"""Indirect light (instant radiosity, VPLs) against Cycles rendered in the test with the
same bounce count: the diffuse Cornell box (sample_blends/cornell_box.blend) at 48x48.

Stated tolerances (measured values in the README, "Indirect light"):
- image mean within 2% of Cycles for 1 and 3 bounces; `LC Indirect` mean within 4% of
  Cycles(bounces) - Cycles(0);
- per region (floor, ceiling, back, left, right wall, floor in the boxes' shadows) mean
  within 6% (the shadow region: 10%, it is small (about 20 pixels) and dominated by
  indirect light);
- no NaN/Inf; fireflies: no pixel above 2.5x the median of its 3x3 neighbours on the same
  surface in `LC Indirect`, near VPLs and in the corners (pixels where surfaces meet), and the
  3x3-smoothed image within 1.6x of the smoothed Cycles image everywhere (measured max 1.51,
  in a corner where a 3x3 window straddles surfaces of very different brightness).
Cycles uses 1024 samples per pixel: its own per-pixel noise is a few percent, the
region means are far below 1%."""
import pathlib

import bpy
import numpy as np
import pytest
import scenes as S

ROOT = pathlib.Path(__file__).resolve().parent.parent
RES = 48
VPLS = 20000
CLAMP = 0.05


def cornell():
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "cornell_box.blend"))
    sc = bpy.context.scene
    sc.render.resolution_x = sc.render.resolution_y = RES
    sc.render.resolution_percentage = 100
    vl = sc.view_layers[0]
    vl.use_pass_normal = True
    return S.one_sample(sc)


def box3(a):
    """3x3 neighbourhood stack (edge pixels repeat)."""
    p = np.pad(a, 1, mode='edge')
    h, w = a.shape
    return np.stack([p[i:i + h, j:j + w] for i in range(3) for j in range(3)])


def regions(normal, direct):
    n = normal
    m = {
        "floor": n[..., 2] > 0.99,
        "ceiling": n[..., 2] < -0.99,
        "back": n[..., 1] < -0.99,
        "left": n[..., 0] > 0.99,   # the red wall, seen from inside (normal +x)
        "right": n[..., 0] < -0.99,  # the green wall
    }
    floor_direct = direct[m["floor"]]
    m["shadows"] = m["floor"] & (direct < 0.3 * np.median(floor_direct))
    # Corners and edges: a different surface within the 3x3 neighbourhood.
    key = surface_key(n)
    m["corners"] = (box3(key) != key[None]).any(0)
    return m


def surface_key(normal):
    return np.round(normal, 2) @ np.array([1.0, 10.0, 100.0])


def same_surface_median(y, key):
    """Median of each pixel's 3x3 neighbours on the same surface (itself included): a
    surface edge is not a firefly."""
    vals, keys = box3(y), box3(key)
    vals = np.where(keys == key[None], vals, np.nan)
    return np.nanmedian(vals, 0)


_CYCLES = {}


def cycles(bounces, samples):
    k = (bounces, samples)
    if k not in _CYCLES:
        _CYCLES[k] = S.rgb(S.render_cycles(cornell(), samples=samples, bounces=bounces))
    return _CYCLES[k]


@pytest.mark.parametrize("bounces", [1, 3])
def test_cornell_box_indirect_matches_cycles(addon, bounces):
    ours = S.render_lightcuts(cornell(), 'LIGHTCUTS', indirect_bounces=bounces, vpl_count=VPLS,
                              vpl_clamp_distance=CLAMP)
    st = addon.engine.LAST_STATS
    ref = cycles(bounces, 1024)
    ref0 = cycles(0, 256)
    img = S.rgb(ours)
    ind = ours["LC Indirect"]
    assert np.isfinite(img).all() and np.isfinite(ind).all()
    # Photons leave through the open front: fewer VPLs than asked for with more bounces.
    assert st["indirect_bounces"] == bounces and st["vpls"] > 0.5 * VPLS
    assert f"{bounces} bounce" in st["simulated"]["indirect light"]
    assert "indirect oriented" in st["simulated"]["light trees"]
    # The passes add up: direct + environment + indirect = combined.
    np.testing.assert_allclose(ours["LC Direct"] + ours["LC Environment"] + ind, img, rtol=1e-4, atol=1e-5)

    mean_err = img.mean() / ref.mean() - 1.0
    ind_err = ind.mean() / (ref - ref0).mean() - 1.0
    print(f"bounces {bounces}: mean error {mean_err:+.4f}, indirect error {ind_err:+.4f}, "
          f"{st['shadow_rays_per_pixel']:.1f} shadow rays/pixel, {st['vpls']} VPLs")
    assert abs(mean_err) < 0.02, mean_err
    assert abs(ind_err) < 0.04, ind_err

    regs = regions(ours["Normal"], ours["LC Direct"].mean(-1))
    a, b = img.mean(-1), ref.mean(-1)
    for name, m in regs.items():
        if name == "corners":
            continue
        assert m.sum() >= 8, name
        e = a[m].mean() / b[m].mean() - 1.0
        print(f"  {name}: {m.sum()} px, error {e:+.4f}")
        assert abs(e) < (0.10 if name == "shadows" else 0.06), (name, e)

    # Fireflies: near VPLs (everywhere on the walls) and in the corners.
    y = ind.mean(-1)
    med = same_surface_median(y, surface_key(ours["Normal"]))
    spike = y / np.maximum(med, 0.05 * y.mean())
    print(f"  firefly ratio: max {spike.max():.2f} (corners {spike[regs['corners']].max():.2f})")
    assert spike.max() < 2.5
    sm_a, sm_b = box3(a).mean(0), box3(b).mean(0)
    ratio = sm_a / np.maximum(sm_b, 0.05 * b.mean())
    print(f"  smoothed ratio to Cycles: max {ratio.max():.2f}, corners {ratio[regs['corners']].max():.2f}")
    assert ratio.max() < 1.6


def test_clamp_removes_little_energy_and_is_monotone(addon):
    """The clamp's bias: energy removed relative to the unclamped VPL sum (same VPLs)."""
    ind = {}
    for c in (0.0, 0.05, 0.2):
        p = S.render_lightcuts(cornell(), 'LIGHTCUTS', indirect_bounces=1, vpl_count=VPLS, vpl_clamp_distance=c)
        ind[c] = p["LC Indirect"].mean()
    removed = {c: 1.0 - ind[c] / ind[0.0] for c in (0.05, 0.2)}
    print("clamp bias (fraction of indirect removed):", removed)
    assert -1e-3 <= removed[0.05] <= removed[0.2] + 1e-3
    assert removed[0.05] < 0.02 and removed[0.2] < 0.08


def test_lightcuts_with_vpls_agree_with_the_reference(addon):
    """Cut selection over direct and indirect together stays within the error ratio."""
    kw = dict(indirect_bounces=2, vpl_count=4000, vpl_clamp_distance=CLAMP)
    sc = cornell()
    sc.render.resolution_x = sc.render.resolution_y = 24
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE', **kw)
    cut = S.render_lightcuts(sc, 'LIGHTCUTS', **kw)
    st = addon.engine.LAST_STATS
    assert abs(S.rgb(cut).mean() / S.rgb(ref).mean() - 1.0) < 0.01
    assert abs(cut["LC Indirect"].mean() / ref["LC Indirect"].mean() - 1.0) < 0.02
    # Far fewer rays than lights: the cut spans both groups.
    assert st["shadow_rays_per_pixel"] < 0.1 * (st["point_lights"] + st["vpls"])


def test_vpls_are_deterministic_from_the_seed(addon):
    a = S.render_lightcuts(cornell(), 'LIGHTCUTS', indirect_bounces=2, vpl_count=3000, seed=3)["LC Indirect"]
    b = S.render_lightcuts(cornell(), 'LIGHTCUTS', indirect_bounces=2, vpl_count=3000, seed=3)["LC Indirect"]
    c = S.render_lightcuts(cornell(), 'LIGHTCUTS', indirect_bounces=2, vpl_count=3000, seed=4)["LC Indirect"]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_no_bounce_costs_nothing(addon, monkeypatch):
    """0 bounces: no photon traced, no VPL, no indirect tree, LC Indirect black, even
    though Cycles' own settings (4 diffuse bounces) exist and the toggle is off."""
    monkeypatch.setattr(addon.indirect, "generate_vpls", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("no VPLs may be traced without a bounce")))
    sc = cornell()
    sc.render.resolution_x = sc.render.resolution_y = 16
    assert sc.cycles.diffuse_bounces > 0
    p = S.render_lightcuts(sc, 'LIGHTCUTS', indirect_bounces=0, use_cycles_bounces=False)
    st = addon.engine.LAST_STATS
    assert st["vpls"] == 0 and st["vpl_rays"] == 0
    assert st["simulated"]["indirect light"].startswith("skipped, no bounces")
    assert st["simulated"]["light trees"].startswith("1 (oriented)")
    assert np.abs(p["LC Indirect"]).max() == 0.0
    # Cycles' light paths with Max Bounces 0: also nothing.
    sc.cycles.max_bounces = 0
    S.render_lightcuts(sc, 'LIGHTCUTS', use_cycles_bounces=True, indirect_bounces=3)
    assert addon.engine.LAST_STATS["vpls"] == 0


def test_bounces_from_cycles_light_paths(addon):
    sc = cornell()
    sc.render.resolution_x = sc.render.resolution_y = 16
    sc.cycles.max_bounces, sc.cycles.diffuse_bounces = 8, 2
    S.render_lightcuts(sc, 'LIGHTCUTS', use_cycles_bounces=True, indirect_bounces=0, vpl_count=2000)
    st = addon.engine.LAST_STATS
    assert st["indirect_bounces"] == 2
    assert "Cycles light paths" in st["simulated"]["indirect light"]


def glossy_floor_cornell(roughness=0.2):
    sc = cornell()
    m = bpy.data.materials.new("GlossyFloor")
    m.use_nodes = True
    p = m.node_tree.nodes["Principled BSDF"]
    p.inputs["Base Color"].default_value = (0.3, 0.3, 0.3, 1.0)
    p.inputs["Roughness"].default_value = roughness
    p.inputs["Metallic"].default_value = 1.0
    floor = bpy.data.objects["Floor"]
    floor.data.materials.clear()
    floor.data.materials.append(m)
    return sc


def test_vpl_glossy_clamp_removes_vpl_highlights_and_leaves_diffuse_alone(addon):
    """A metal floor (roughness 0.2) lit by VPLs shows the VPLs themselves as highlights;
    the glossy clamp (default 16) flattens them, at a stated bias on the floor, and does
    not touch diffuse surfaces."""
    kw = dict(indirect_bounces=1, vpl_count=VPLS, vpl_clamp_distance=CLAMP)
    off = S.render_lightcuts(glossy_floor_cornell(), 'LIGHTCUTS', vpl_glossy_clamp=0.0, **kw)
    on = S.render_lightcuts(glossy_floor_cornell(), 'LIGHTCUTS', **kw)
    assert bpy.context.scene.lightcuts.vpl_glossy_clamp == 16.0
    key = surface_key(on["Normal"])
    floor = on["Normal"][..., 2] > 0.99
    ratios = {}
    for name, p in (("off", off), ("on", on)):
        y = p["LC Indirect"].mean(-1)
        assert np.isfinite(y).all()
        spike = y / np.maximum(same_surface_median(y, key), 0.05 * y[floor].mean())
        ratios[name] = (spike[floor].max(), y[floor].mean())
    removed = 1.0 - ratios["on"][1] / ratios["off"][1]
    print(f"floor highlights (max / same-surface 3x3 median): off {ratios['off'][0]:.1f}, on {ratios['on'][0]:.1f}; "
          f"floor indirect removed {removed:.3f}")
    assert ratios["on"][0] < 0.6 * ratios["off"][0]
    assert 0.0 < removed < 0.5
    # Diffuse surfaces: the same pixels, bit for bit.
    np.testing.assert_array_equal(on["LC Indirect"][~floor], off["LC Indirect"][~floor])


def test_vpl_glossy_clamp_setting_is_validated(addon):
    import importlib

    import lightcuts_core as core
    Settings = importlib.import_module(addon.__name__ + ".settings").Settings
    clamp = lambda f: Settings(vpl_glossy_clamp=f).vpl_glossy_clamp_term()  # noqa: E731
    assert clamp(0.0) == 0.0
    assert clamp(0.5) == pytest.approx(1 / np.pi)  # never below diffuse
    assert clamp(16.0) == pytest.approx(16 / np.pi)
    lights = core.Lights(np.uint8([0]), np.float32([[0, 0, 1]]), np.float32([[0, 0, -1]]), np.ones((1, 3), np.float32),
                         np.float32([-2.0]), np.float32([1.0]), np.bool_([True]))
    p = np.zeros((1, 3), np.float32)
    n = np.float32([[0, 0, 1]])
    kw = dict(min_distance=1e-4, ray_epsilon=1e-5, far=1e7)
    core.Integrator.reference(lights, core.ShadingInput(p, n, n, n),
                              core.ShadingParams(**kw, vpl_glossy_clamp=1 / np.pi))
    for bad in (0.1, -1.0, float("nan")):
        with pytest.raises(ValueError, match="vpl_glossy_clamp"):
            core.ShadingParams(**kw, vpl_glossy_clamp=bad)
