"""Light linking, shadow linking and light groups.

The export (which emitter lights, which object blocks, which group each emitter is in) is
checked against the rules Blender states for its Include/Exclude collections. The renders
against Cycles are expected to fail until the core takes light sets, per-ray blocker sets and
per-group results (strict xfail: they start failing the suite the day they pass, so that the
marker goes); until then the render names each link (tests/test_named_features.py)."""
import importlib

import bpy
import numpy as np
import pytest
import scenes as S

NEEDS_CORE = "light sets, shadow-ray blocker sets and per-group results in the core (after the issue 13 rework)"


def linking_module():
    return importlib.import_module("bl_ext.user_default.lightcuts.export.linking")


def _collection(name, entries, children=()):
    """A light-linking collection: entries [(object, 'INCLUDE'|'EXCLUDE')], child collections
    [(collection, state)]."""
    c = bpy.data.collections.new(name)
    for ob, state in entries:
        c.objects.link(ob)
        c.collection_objects[len(c.objects) - 1].light_linking.link_state = state
    for child, state in children:
        c.children.link(child)
        c.collection_children[len(c.children) - 1].light_linking.link_state = state
    return c


def linked_scene():
    """A floor and two boxes, a key light that lights only box A (and the floor), a fill light
    whose shadows box B does not block, each light in a light group."""
    sc = S.plane_scene(res=(40, 30), occluder=False)
    floor = bpy.data.objects["Plane"]
    a = S.add_box("A", (0.5, 0.5, 0.8), (-0.6, 0.3, 0.4), S.diffuse_material("MA", (0.8, 0.3, 0.2)))
    b = S.add_box("B", (0.5, 0.5, 0.8), (0.6, 0.3, 0.4), S.diffuse_material("MB", (0.2, 0.4, 0.8)))
    key = S.add_light('POINT', (-1.5, -1.0, 2.5), 400.0)
    key.name = "Key"
    fill = S.add_light('POINT', (1.8, -0.5, 1.5), 250.0)
    fill.name = "Fill"
    extra = _collection("KeyExtra", [(floor, 'INCLUDE')])
    key.light_linking.receiver_collection = _collection("KeyLit", [(a, 'INCLUDE'), (b, 'EXCLUDE')],
                                                        [(extra, 'INCLUDE')])
    fill.light_linking.blocker_collection = _collection("FillBlocks", [(b, 'EXCLUDE')])
    vl = bpy.context.view_layer
    for name in ("KeyGroup", "FillGroup"):
        vl.lightgroups.add(name=name)
    key.lightgroup, fill.lightgroup = "KeyGroup", "FillGroup"
    return sc


def test_the_export_follows_blenders_include_and_exclude_rules(empty_scene, addon):
    sc = linked_scene()
    lk = linking_module().export_linking(sc.objects, bpy.context.view_layer, sc.world)
    names = ["Plane", "A", "B"]
    assert [lk.lights("Key", n) for n in names] == [True, True, False]  # includes: only those
    assert [lk.lights("Fill", n) for n in names] == [True, True, True]  # no collection: everything
    assert [lk.blocks("Fill", n) for n in names] == [True, True, False]  # only excludes: all but those
    assert [lk.blocks("Key", n) for n in names] == [True, True, True]
    ids, sets = lk.light_sets(["Key", "Fill"], names)
    assert ids == [0, 0, 1] and sets == [["Key", "Fill"], ["Fill"]]
    assert lk.groups == {"Key": "KeyGroup", "Fill": "FillGroup"} and lk.group_names == ["KeyGroup", "FillGroup"]


def _compare(sc):
    ours = S.render_lightcuts(sc, 'REFERENCE')
    S.render_cycles_settings(sc, samples=16)
    ref = S.render_to_exr(sc)
    return ours, ref


@pytest.mark.xfail(strict=True, reason=NEEDS_CORE)
def test_light_and_shadow_linking_as_cycles(empty_scene, addon):
    ours, ref = _compare(linked_scene())
    o, r = ours["Combined"][..., :3], ref["Combined"][..., :3]
    rel = np.abs(o - r) / np.maximum(r, 0.05 * r.mean())
    assert np.percentile(rel, 99) < 0.005


@pytest.mark.xfail(strict=True, reason=NEEDS_CORE)
def test_light_group_passes_as_cycles(empty_scene, addon):
    ours, ref = _compare(linked_scene())
    for g in ("KeyGroup", "FillGroup"):
        name = f"Combined_{g}"
        assert name in ref, sorted(ref)
        np.testing.assert_allclose(ours[name][..., :3], ref[name][..., :3], rtol=5e-3, atol=1e-4)
