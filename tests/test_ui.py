"""The panels a Cycles user knows, through the installed add-on: every panel Blender shows for
Lightcuts belongs to a feature the engine honours (features.py), none is shown for a feature it
ignores, and the panels draw the rows they promise (drawn into a recording layout: bpy has no
window here). Also the settings behind them (percentage, angle, header checkboxes) and the
quality presets made with Blender's preset machinery."""
import math
import os
import types

import bpy
import pytest


class Layout:
    """Records what a panel draws: ('prop', data, name), ('operator', idname), ..."""

    def __init__(self, log=None):
        self.log = [] if log is None else log

    def __setattr__(self, k, v):  # use_property_split, active, enabled, emboss, ...
        object.__setattr__(self, k, v)

    def prop(self, data, name, **kw):
        self.log.append(("prop", data, name, kw))

    def operator(self, idname, **kw):
        self.log.append(("operator", idname, kw))
        return types.SimpleNamespace()

    def template_list(self, *args, **kw):
        self.log.append(("template_list", args[2], args[3]))

    def template_ID(self, data, name, **kw):
        self.log.append(("template_ID", data, name, kw))

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)

        def call(*args, **kw):
            self.log.append((name,) + args)
            return Layout(self.log)
        return call

    def props(self):
        return [(e[1], e[2]) for e in self.log if e[0] == "prop"]

    def names(self):
        return [e[2] for e in self.log if e[0] == "prop"]


def draw(cls, context, header=False):
    panel = types.SimpleNamespace(layout=Layout(), bl_space_type='PROPERTIES')
    (cls.draw_header if header else cls.draw)(panel, context)
    return panel.layout


def ctx(scene, ob=None, **kw):
    c = dict(engine='LIGHTCUTS', scene=scene, view_layer=bpy.context.view_layer, object=ob,
             light=ob.data if ob is not None and ob.type == 'LIGHT' else None,
             material=ob.active_material if ob is not None and ob.type == 'MESH' else None,
             material_slot=None, space_data=None, world=scene.world, workspace=None)
    c.update(kw)
    return types.SimpleNamespace(**c)


def panel_classes():
    out = {}
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name, None)
        if isinstance(cls, type) and issubclass(cls, bpy.types.Panel) and cls is not bpy.types.Panel:
            out[name] = cls
    return out


def shown_for_lightcuts(panels):
    """Panels Blender offers when the engine is LIGHTCUTS: those listing it in COMPAT_ENGINES, and
    children without COMPAT_ENGINES of their own under a shown parent (they follow the parent)."""
    shown = {n for n, c in panels.items()
             if isinstance(getattr(c, "COMPAT_ENGINES", None), set) and 'LIGHTCUTS' in c.COMPAT_ENGINES}
    grew = True
    while grew:
        grew = False
        for n, c in panels.items():
            parent = getattr(c, "bl_parent_id", "")
            if n not in shown and parent in shown and not isinstance(getattr(c, "COMPAT_ENGINES", None), set):
                shown.add(n)
                grew = True
    return shown


def test_every_panel_shown_for_lightcuts_belongs_to_an_honoured_feature(addon):
    features = addon.features
    panels = panel_classes()
    shown = shown_for_lightcuts(panels)
    assert len(shown) > 150  # Blender's data, physics, output... panels are there
    bad = []
    for name in sorted(shown):
        cls = panels[name]
        ours = cls.__module__.startswith(addon.__name__)
        feature = getattr(cls, "lc_feature", None) if ours else features.feature_of(name)
        if ours and feature is None:
            continue  # the engine's own settings
        if feature is None or not features.honoured(feature):
            bad.append(f"{name} ({cls.bl_label!r}): feature {feature}")
    assert not bad, "panels shown for features the engine does not honour:\n" + "\n".join(bad)
    # Every Blender panel that lists BLENDER_RENDER (the panels meant for any engine) is classified
    # in the table, so a new one is decided on rather than shown or hidden by accident.
    unknown = [n for n, c in panels.items() if 'BLENDER_RENDER' in (getattr(c, "COMPAT_ENGINES", None) or ())
               and features.feature_of(n) is None and n not in features.REPLACED]
    assert not unknown, f"panels missing from features.FEATURES: {unknown}"


def test_no_panel_for_a_feature_the_engine_ignores(addon):
    features = addon.features
    panels = panel_classes()
    shown = shown_for_lightcuts(panels)
    ignored = [n for n, f in features.FEATURES.items() if not f.honoured]
    for name in ignored:
        for p in features.FEATURES[name].panels:
            assert p not in shown, f"{p} is shown although '{name}' is not honoured"
    for name, f in features.FEATURES.items():
        if f.honoured:
            missing = [p for p in f.panels if p in panels and p not in shown]
            assert not missing, f"honoured feature '{name}' but panels hidden: {missing}"
    # Replaced Blender panels are not shown beside the engine's own (no second "Light" panel).
    for blender_panel, ours in features.REPLACED.items():
        assert blender_panel not in shown and ours in shown
    # Light linking (children of Object > Shading), stereoscopy and holdout while ignored.
    if not features.honoured("light_linking"):
        assert not {"OBJECT_PT_shading", "OBJECT_PT_light_linking", "OBJECT_PT_shadow_linking"} & shown
    if not features.honoured("stereoscopy"):
        assert not {"RENDER_PT_stereoscopy", "DATA_PT_camera_stereoscopy", "RENDER_PT_output_views"} & shown
    ob = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))
    drawn = draw(addon.ui.OBJECT_PT_lightcuts_visibility, ctx(bpy.context.scene, ob)).names()
    assert ("is_holdout" in drawn) == features.honoured("holdout")
    assert ("is_shadow_catcher" in drawn) == features.honoured("shadow_catcher")


def test_material_slot_panel_adds_assigns_and_creates_materials(empty_scene):
    panel = bpy.types.EEVEE_MATERIAL_PT_context_material
    me = bpy.data.meshes.new("M")
    ob = bpy.data.objects.new("M", me)
    empty_scene.collection.objects.link(ob)
    c = ctx(empty_scene, ob)
    assert panel.poll(c)
    log = draw(panel, c).log
    assert ("template_list", ob, "material_slots") in log
    ops = [e[1] for e in log if e[0] == "operator"]
    assert "object.material_slot_add" in ops and "object.material_slot_remove" in ops
    ids = [e for e in log if e[0] == "template_ID"]
    assert any(e[2] == "active_material" and e[3].get("new") == "material.new" for e in ids)
    # In Edit Mode the Assign button is drawn too.
    c.object = types.SimpleNamespace(material_slots=[], mode='EDIT', active_material=None)
    assert "object.material_slot_assign" in [e[1] for e in draw(panel, c).log if e[0] == "operator"]


def test_light_panels_draw_the_spot_cone_and_one_type_row(addon, empty_scene):
    ui = addon.ui
    spot = bpy.data.lights.new("Spot", 'SPOT')
    ob = bpy.data.objects.new("Spot", spot)
    c = ctx(empty_scene, ob)
    panels = panel_classes()
    light_panels = [n for n in shown_for_lightcuts(panels) if getattr(panels[n], "bl_context", "") == "data"
                    and panels[n].bl_label == "Light" and panels[n].poll(c)]
    assert light_panels == ["DATA_PT_lightcuts_light"]
    main = draw(ui.DATA_PT_lightcuts_light, c).names()
    assert main.count("type") == 1
    assert {"color", "energy", "shadow_soft_size", "use_shadow"} <= set(main)
    assert ui.DATA_PT_lightcuts_spot.poll(c)
    assert {"spot_size", "spot_blend"} <= set(draw(ui.DATA_PT_lightcuts_spot, c).names())
    area = bpy.data.objects.new("Area", bpy.data.lights.new("Area", 'AREA'))
    assert not ui.DATA_PT_lightcuts_spot.poll(ctx(empty_scene, area))
    assert {"shape", "size"} <= set(draw(ui.DATA_PT_lightcuts_light, ctx(empty_scene, area)).names())


def test_film_ray_visibility_and_engine_sub_panels(addon, empty_scene):
    ui = addon.ui
    c = ctx(empty_scene)
    assert draw(ui.RENDER_PT_lightcuts_film_transparent, c, header=True).props() == [
        (empty_scene.render, "film_transparent")]
    assert {"pixel_filter", "filter_width"} <= set(draw(ui.RENDER_PT_lightcuts_film, c).names())
    ob = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))
    oc = ctx(empty_scene, ob)
    assert ui.OBJECT_PT_lightcuts_ray_visibility.poll(oc)
    assert draw(ui.OBJECT_PT_lightcuts_ray_visibility, oc).names() == ["visible_camera", "visible_shadow"]
    assert not ui.OBJECT_PT_lightcuts_ray_visibility.poll(ctx(empty_scene, bpy.data.objects.new("E", None)))
    subs = {"Sampling": ui.RENDER_PT_lightcuts_sampling, "Lights to Points": ui.RENDER_PT_lightcuts_lights,
            "Indirect": ui.RENDER_PT_lightcuts_indirect, "Reconstruction": ui.RENDER_PT_lightcuts_reconstruction,
            "Performance": ui.RENDER_PT_lightcuts_performance}
    for label, cls in subs.items():
        assert cls.bl_label == label and cls.bl_parent_id == "RENDER_PT_lightcuts"
    assert "error_percent" in draw(ui.RENDER_PT_lightcuts_sampling, c).names()
    assert {"threads_mode", "threads", "tile_size"} <= set(draw(ui.RENDER_PT_lightcuts_performance, c).names())
    assert draw(ui.RENDER_PT_lightcuts_indirect, c, header=True).names() == ["use_indirect"]
    assert draw(ui.RENDER_PT_lightcuts_reconstruction, c, header=True).names() == ["use_reconstruction"]
    # Indirect: the Light Paths' own Max Bounces and Diffuse by default, the engine's count as override.
    lp = draw(ui.RENDER_PT_lightcuts_indirect, c).props()
    assert (empty_scene.cycles, "max_bounces") in lp and (empty_scene.cycles, "diffuse_bounces") in lp
    empty_scene.lightcuts.use_cycles_bounces = False
    assert "indirect_bounces" in draw(ui.RENDER_PT_lightcuts_indirect, c).names()
    # Every setting of scene.lightcuts is drawn in some panel (none left out of the split).
    drawn = set()
    for cls in list(subs.values()) + [ui.RENDER_PT_lightcuts, ui.RENDER_PT_lightcuts_film]:
        empty_scene.lightcuts.use_cycles_bounces = not empty_scene.lightcuts.use_cycles_bounces
        drawn |= set(draw(cls, c).names()) | set(draw(cls, c).names())
        if hasattr(cls, "draw_header"):
            drawn |= set(draw(cls, c, header=True).names())
    empty_scene.lightcuts.use_cycles_bounces = False
    drawn |= set(draw(ui.RENDER_PT_lightcuts_indirect, c).names())
    settings = {p.identifier for p in empty_scene.lightcuts.bl_rna.properties
                if p.identifier not in {"rna_type", "name"}}
    assert settings - drawn == {"error_ratio"}  # shown as error_percent


def test_percentage_angle_and_header_properties(addon, empty_scene):
    s = empty_scene.lightcuts
    assert s.error_ratio == pytest.approx(0.02) and s.error_percent == pytest.approx(2.0)
    s.error_percent = 5.0
    assert s.error_ratio == pytest.approx(0.05)
    prop = s.bl_rna.properties["recon_normal_angle"]
    assert prop.subtype == 'ANGLE' and s.recon_normal_angle == pytest.approx(math.radians(30), rel=1e-6)
    settings = addon.settings.Settings.from_scene(empty_scene)
    assert settings.reconstruction.normal_angle == 30.0  # exactly: the thresholds are those of before
    s.recon_normal_angle = math.radians(12.5)
    assert addon.settings.Settings.from_scene(empty_scene).reconstruction.normal_angle == 12.5
    assert addon.settings.normal_angle_degrees(30.0) == 30.0  # a value stored in degrees by an older version
    s.integrator = 'LIGHTCUTS'
    s.use_reconstruction = True
    assert s.integrator == 'RECONSTRUCTION'
    s.use_reconstruction = False
    assert s.integrator == 'LIGHTCUTS'
    s.integrator = 'REFERENCE'
    s.use_reconstruction = False
    assert s.integrator == 'REFERENCE'


def test_quality_presets_with_blenders_preset_machinery(addon, empty_scene, tmp_path):
    presets = addon.presets
    dirs = bpy.utils.preset_paths(presets.SUBDIR)
    found = sorted(f for d in dirs for f in os.listdir(d) if f.endswith(".py"))
    assert {"Preview.py", "Production.py", "Reference.py"} <= set(found)
    s = empty_scene.lightcuts
    expect = {"Preview": ('STOCHASTIC', 0.05, 16), "Production": ('STOCHASTIC', 0.02, 512),
              "Reference": ('REFERENCE', 0.02, 256)}
    for path in presets.shipped_presets():
        name = os.path.splitext(os.path.basename(path))[0]
        r = bpy.ops.script.execute_preset(filepath=path, menu_idname="LIGHTCUTS_PT_quality_presets")
        assert r == {'FINISHED'}
        assert (s.integrator, round(s.error_ratio, 4), s.samples) == expect[name]
    # A user's own preset: written by AddPresetBase, read back by the same machinery.
    s.integrator, s.error_ratio, s.area_light_samples = 'LIGHTCUTS', 0.0125, 33
    assert bpy.ops.lightcuts.quality_preset_add(name="My Quality") == {'FINISHED'}
    user = [os.path.join(d, "My_Quality.py") for d in bpy.utils.preset_paths(presets.SUBDIR)
            if os.path.exists(os.path.join(d, "My_Quality.py"))]
    assert user, "the added preset is not where Blender's preset menu looks"
    s.error_ratio, s.area_light_samples = 0.3, 1
    bpy.ops.script.execute_preset(filepath=user[0], menu_idname="LIGHTCUTS_PT_quality_presets")
    assert s.error_ratio == pytest.approx(0.0125) and s.area_light_samples == 33
    os.remove(user[0])
