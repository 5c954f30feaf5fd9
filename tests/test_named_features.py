"""What the engine does not simulate is named: one warning per feature and object, in the render's
warnings (`stats["warnings"]`) and in the comparison's "not a faithful comparison" list
(`compare.cycles.scene_issues`), with the same text; a plain scene names nothing."""
import bpy
import scenes as S


def _plain_scene():
    sc = S.plane_scene(res=(16, 12))
    S.add_light('POINT', (0.5, -0.5, 2.5), 200.0)
    return sc


def _material_with(name, socket, make_node):
    m = S.diffuse_material(name, (0.5, 0.5, 0.5))
    nt = m.node_tree
    out = next(n for n in nt.nodes if n.bl_idname == 'ShaderNodeOutputMaterial')
    node = make_node(nt)
    nt.links.new(node.outputs[0], out.inputs[socket])
    return m


def _add_to_new_collection(sc, ob, name):
    coll = bpy.data.collections.new(name)
    sc.collection.children.link(coll)
    sc.collection.objects.unlink(ob)
    coll.objects.link(ob)
    return coll


def _feature_scene():
    sc = _plain_scene()
    box = bpy.data.objects["Box"]
    fog = _material_with("Fog", 'Volume', lambda nt: nt.nodes.new('ShaderNodeVolumePrincipled'))
    box.data.materials.clear()
    box.data.materials.append(fog)
    bumpy = _material_with("Bumpy", 'Displacement', lambda nt: nt.nodes.new('ShaderNodeDisplacement'))
    plane = bpy.data.objects["Plane"]
    plane.data.materials.clear()
    plane.data.materials.append(bumpy)
    vol = bpy.data.objects.new("Cloud", bpy.data.volumes.new("Cloud"))
    sc.collection.objects.link(vol)
    catcher = S.add_box("Catcher", (0.3, 0.3, 0.3), (-0.8, 0.0, 0.15), None)
    catcher.is_shadow_catcher = True
    linked = S.add_box("Linked", (0.3, 0.3, 0.3), (0.8, -0.6, 0.15), None)
    linked.light_linking.receiver_collection = bpy.data.collections.new("Receivers")
    linked.light_linking.blocker_collection = bpy.data.collections.new("Blockers")
    ind = S.add_box("IndirectOnly", (0.3, 0.3, 0.3), (-0.8, 0.8, 0.15), None)
    _add_to_new_collection(sc, ind, "Bounce")
    bpy.context.view_layer.layer_collection.children["Bounce"].indirect_only = True
    lamp = S.add_light('POINT', (-1.0, -1.0, 2.0), 50.0)
    lamp.name = "Noded"
    tree = S.blender_env.compat.ensure_shader_tree(lamp.data)
    tree.nodes.new('ShaderNodeTexNoise')
    wt = sc.world.node_tree
    wout = next(n for n in wt.nodes if n.bl_idname == 'ShaderNodeOutputWorld')
    wt.links.new(wt.nodes.new('ShaderNodeVolumeScatter').outputs[0], wout.inputs['Volume'])
    sc.render.use_motion_blur = True
    sc.render.use_multiview = True
    sc.render.views_format = 'MULTIVIEW'
    glow = bpy.data.materials.new("Glow")
    nt = S.blender_env.compat.ensure_shader_tree(glow)
    nt.nodes.clear()
    mix = nt.nodes.new('ShaderNodeMixShader')
    mix.inputs['Fac'].default_value = 0.5
    nt.links.new(nt.nodes.new('ShaderNodeBsdfTransparent').outputs[0], mix.inputs[1])
    nt.links.new(nt.nodes.new('ShaderNodeEmission').outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], nt.nodes.new('ShaderNodeOutputMaterial').inputs['Surface'])
    S.add_box("Lantern", (0.2, 0.2, 0.2), (0.8, 0.8, 0.5), glow)
    vl = bpy.context.view_layer
    vl.aovs.add().name = "Dirt"
    vl.lightgroups.add(name="Key")
    vl.use_pass_cryptomatte_object = True
    vl.use_pass_emit = True
    vl.use_pass_glossy_direct = True
    return sc


def scene_issues(scene):
    import importlib
    return importlib.import_module("bl_ext.user_default.lightcuts.compare.cycles").scene_issues(scene)


EXPECTED = [
    "object 'Box': volume shader of material 'Fog' not simulated",
    "object 'Plane': displacement (as bump) of material 'Bumpy' not simulated",
    "object 'Cloud': volume object not simulated (rendered as empty space)",
    "object 'Catcher': shadow catcher not simulated (rendered as an ordinary object)",
    "object 'Linked': light linking not simulated (every light lights and shadows it)",
    "object 'Linked': shadow linking not simulated (every light lights and shadows it)",
    "object 'IndirectOnly': indirect-only collection not simulated (rendered as visible)",
    "light 'Noded': its shader nodes are ignored by Lightcuts",
    "motion blur not simulated (every object at the frame's time)",
    "AOV passes not written: Dirt",
    "light group passes not written: Key",
    "Cryptomatte passes not written",
    "passes not written: Emit, GlossDir",
    "multi-view: every view is rendered with the active camera's lens and sensor (its own camera's position)",
]
#: Named by the render's export (the comparison lists them after rendering).
EXPECTED_RENDER = [
    "material 'Glow': its emission lights the scene unweighted by its alpha (what the camera sees of it is weighted)",
    "indirect light: photons treat see-through surfaces as opaque (VPLs on them are not weighted by their alpha)",
]


def test_each_named_feature_is_in_the_render_warnings_and_the_compare_issues(empty_scene, addon):
    sc = _feature_scene()
    sc.render.engine = 'LIGHTCUTS'
    sc.lightcuts.use_cycles_bounces = False  # the engine's own bounce count below
    sc.lightcuts.indirect_bounces, sc.lightcuts.vpl_count = 1, 200
    bpy.ops.render.render()  # not written: multi-view files are one per view
    warnings = addon.engine.LAST_STATS["warnings"]
    issues = scene_issues(sc)
    for w in EXPECTED + [f"world '{sc.world.name}': volume not simulated"]:
        assert w in warnings, (w, warnings)
        assert w in issues, (w, issues)
    for w in EXPECTED_RENDER:
        assert w in warnings, (w, warnings)
    assert len([w for w in warnings if w.startswith("object 'Linked'")]) == 2  # one per feature and object


def test_a_plain_scene_names_nothing(empty_scene, addon):
    sc = _plain_scene()
    S.render_lightcuts(sc, 'LIGHTCUTS')
    assert addon.engine.LAST_STATS["warnings"] == []
    assert scene_issues(sc) == []
