"""The Mist, IndexOB and IndexMA passes through the installed add-on against Cycles' own passes
(pixel centres, so that both engines see the same surface in every pixel): registered for the
compositor, written to the EXR, and equal to Cycles' values. Mist follows World > Mist Pass
(start, depth, falloff) and is weighted through see-through surfaces as Cycles weights it; the
indices come from the first surface at least half opaque (Cycles' alpha threshold; Cycles
decides per sample, so below the threshold its first sample sometimes keeps the surface)."""
import bpy
import numpy as np
import pytest
import scenes as S
from test_transparency import principled_alpha

#: The passes' names in this Blender (5.0 renamed IndexOB and IndexMA).
OB, MA = (S.blender_env.compat.pass_name(n) for n in ("IndexOB", "IndexMA"))


def _scene(falloff='QUADRATIC', pane_alpha=None):
    sc = S.plane_scene(res=(32, 24))
    box, plane = bpy.data.objects["Box"], bpy.data.objects["Plane"]
    box.pass_index, plane.pass_index = 3, 7
    red = S.diffuse_material("Red", (0.8, 0.1, 0.1))
    red.pass_index = 5
    box.data.materials.clear()
    box.data.materials.append(red)
    tall = S.add_box("Tall", (0.4, 0.4, 1.2), (-0.8, 0.6, 0.6), red)
    tall.pass_index = 11
    if pane_alpha is not None:
        pane = S.add_plane(1.6, principled_alpha("Pane", (0.5, 0.5, 0.9), alpha=pane_alpha), z=0.9)
        pane.pass_index = 2
        pane.data.materials[0].pass_index = 9
    S.add_light('POINT', (0.5, -0.5, 2.5), 200.0)
    ms = sc.world.mist_settings
    ms.start, ms.depth, ms.falloff = 3.0, 4.0, falloff
    vl = bpy.context.view_layer
    vl.use_pass_mist = vl.use_pass_object_index = vl.use_pass_material_index = True
    sc.cycles.transparent_max_bounces = 8
    return sc


def assert_mist(ours, ref):
    d = np.abs(ours - ref)
    print(f"Mist: largest difference {d.max():.2e}, 99th percentile {np.percentile(d, 99):.2e}")
    assert np.percentile(d, 99) < 5e-4 and d.mean() < 1e-4


@pytest.mark.parametrize("falloff", ['QUADRATIC', 'LINEAR', 'INVERSE_QUADRATIC'])
def test_mist_and_index_passes_as_cycles(empty_scene, addon, falloff):
    sc = _scene(falloff)
    ours = S.render_lightcuts(sc, 'LIGHTCUTS')
    S.render_cycles_settings(sc, samples=1)  # one sample: the pixel centre, as Lightcuts
    ref = S.render_to_exr(sc)
    for name in ("Mist", OB, MA):
        assert name in ours, sorted(ours)
    assert_mist(ours["Mist"], ref["Mist"])
    assert 0.0 < ref["Mist"].min() < ref["Mist"].max() <= 1.0  # the test sees a range of mist
    for name in (OB, MA):
        same = (ours[name] == ref[name]).mean()
        print(f"{name}: {same:.4f} of the pixels equal, values {np.unique(ref[name])}")
        assert same == 1.0
    assert set(np.unique(ref[OB])) == {0.0, 3.0, 7.0, 11.0}


@pytest.mark.parametrize("pane_alpha", [0.3, 0.7])
def test_mist_and_indices_through_a_see_through_pane(empty_scene, addon, pane_alpha):
    """Cycles picks the see-through part per sample: its mist converges on ours (256 samples,
    all at the pixel centre); its indices come from its first sample: for a pane above the
    alpha threshold the pane, below it the surface behind (or, for some pixels, the pane)."""
    sc = _scene(pane_alpha=pane_alpha)
    ours = S.render_lightcuts(sc, 'LIGHTCUTS')
    S.render_cycles_settings(sc, samples=256)
    sc.cycles.transparent_max_bounces = 8
    ref = S.render_to_exr(sc)
    d = np.abs(ours["Mist"] - ref["Mist"])
    print(f"Mist: largest difference {d.max():.2e}, 99th percentile {np.percentile(d, 99):.2e}")
    assert d.max() < 0.02 and d.mean() < 1e-3
    pane = ours[OB] == 2.0
    if pane_alpha >= 0.5:
        assert pane.any()
        for name in (OB, MA):
            assert (ours[name] == ref[name]).all(), name
    else:
        # Cycles' first sample writes a pane below the threshold in about alpha of its pixels
        # (measured: 14 of 39 at alpha 0.3, for thresholds 0.5 and 0.9): compared elsewhere.
        assert not pane.any()
        seen = (ref[OB] > 0) & (ref[OB] != 2.0)
        for name in (OB, MA):
            assert (ours[name][seen] == ref[name][seen]).all(), name
