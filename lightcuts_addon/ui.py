"""Panels: the engine's own settings, and Blender's standard panels made available."""
import bpy

from . import compat

# Blender panels that work for any engine; those for EEVEE/Workbench/Freestyle stay hidden.
_EXCLUDE_WORDS = ("EEVEE", "freestyle", "FREESTYLE", "gpencil", "grease_pencil", "lightprobe")


def _compat_panels():
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name)
        engines = getattr(cls, "COMPAT_ENGINES", None)
        if not isinstance(engines, set) or 'BLENDER_RENDER' not in engines:
            continue
        if any(w in name for w in _EXCLUDE_WORDS):
            continue
        yield cls


class LightcutsPanel:
    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'
    COMPAT_ENGINES = {'LIGHTCUTS'}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class RENDER_PT_lightcuts(LightcutsPanel, bpy.types.Panel):
    bl_label = "Lightcuts"
    bl_context = "render"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        s = context.scene.lightcuts
        layout.prop(s, "integrator")
        col = layout.column()
        col.active = s.integrator in {'LIGHTCUTS', 'RECONSTRUCTION'}
        col.prop(s, "error_ratio")
        col.prop(s, "max_cut_size")
        layout.prop(s, "samples")
        col = layout.column(heading="Pixel Filter")
        col.prop(s, "pixel_filter", text="")
        sub = col.column()
        sub.active = s.pixel_filter == 'BLACKMAN_HARRIS'
        sub.prop(s, "filter_width")
        if s.integrator == 'RECONSTRUCTION':
            col = layout.column(heading="Reconstruction")
            col.prop(s, "recon_similarity")
            col.prop(s, "recon_glossy_coherence")
            col.prop(s, "recon_normal_angle")
            col.prop(s, "recon_depth_ratio")
            col.prop(s, "recon_shadow_difference")
            col.prop(s, "recon_min_corners")
            col.prop(s, "recon_verify_fraction")
        col = layout.column(heading="Lights to Points")
        col.prop(s, "area_light_samples")
        col.prop(s, "soft_light_samples")
        col.prop(s, "emission_samples")
        col.prop(s, "environment_lights")
        col.prop(s, "environment_resolution")
        col = layout.column(heading="Indirect")
        col.prop(s, "use_cycles_bounces")
        sub = col.column()
        sub.active = not s.use_cycles_bounces
        sub.prop(s, "indirect_bounces")
        col.prop(s, "vpl_count")
        col.prop(s, "vpl_clamp_distance")
        col.prop(s, "vpl_glossy_clamp")
        layout.prop(s, "seed")
        col = layout.column(heading="Performance")
        col.prop(s, "tile_size")
        layout.operator("lightcuts.compare_cycles", icon='IMAGE_REFERENCE')


class VIEWLAYER_PT_lightcuts_passes(LightcutsPanel, bpy.types.Panel):
    bl_label = "Passes"
    bl_context = "view_layer"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        vl = context.view_layer
        col = layout.column(heading="Data")
        col.prop(vl, "use_pass_combined")
        col.prop(vl, "use_pass_z")
        col.prop(vl, "use_pass_normal")
        col.prop(vl, "use_pass_diffuse_color")
        col = layout.column(heading="Lightcuts")
        col.prop(vl.lightcuts, "use_pass_direct")
        col.prop(vl.lightcuts, "use_pass_environment")
        col.prop(vl.lightcuts, "use_pass_indirect")
        col.prop(vl.lightcuts, "use_pass_shadow_rays")
        col.prop(vl.lightcuts, "use_pass_lights")
        col.prop(vl.lightcuts, "use_pass_cut_size")
        col.prop(vl.lightcuts, "use_pass_reconstruction")


class DATA_PT_lightcuts_light(LightcutsPanel, bpy.types.Panel):
    """Blender's own light panel shows only the type for other engines: draw what we use."""
    bl_label = "Light"
    bl_context = "data"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.light is not None

    def draw(self, context):
        layout = self.layout
        light = context.light
        layout.row().prop(light, "type", expand=True)
        layout.use_property_split = True
        col = layout.column()
        row = col.row(align=True)
        temperature = compat.light_has(light, "use_temperature") and light.use_temperature
        if compat.light_has(light, "use_temperature"):
            row.prop(light, "use_temperature", text="")
        row.prop(light, "temperature" if temperature else "color")
        if temperature:
            col.prop(light, "color", text="Tint")
        col.prop(light, "energy")
        if compat.light_has(light, "exposure"):
            col.prop(light, "exposure")
        if light.type in {'POINT', 'SPOT'}:
            col.prop(light, "shadow_soft_size", text="Radius")
        elif light.type == 'SUN':
            col.prop(light, "angle")
        elif light.type == 'AREA':
            col.prop(light, "shape")
            sub = col.column(align=True)
            if light.shape in {'SQUARE', 'DISK'}:
                sub.prop(light, "size")
            else:
                sub.prop(light, "size", text="Size X")
                sub.prop(light, "size_y", text="Y")
            if compat.light_has(light, "normalize"):
                col.prop(light, "normalize")
        col.prop(light, "use_shadow", text="Cast Shadow")


class WORLD_PT_lightcuts_surface(LightcutsPanel, bpy.types.Panel):
    bl_label = "Surface"
    bl_context = "world"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.world is not None

    def draw(self, context):
        world = context.world
        if world.node_tree is None:
            self.layout.prop(world, "color")
            return
        out = next((n for n in world.node_tree.nodes if n.bl_idname == 'ShaderNodeOutputWorld' and n.is_active_output),
                   None)
        if out is None:
            self.layout.label(text="No world output node")
            return
        self.layout.template_node_view(world.node_tree, out, out.inputs['Surface'])


class MATERIAL_PT_lightcuts_surface(LightcutsPanel, bpy.types.Panel):
    bl_label = "Surface"
    bl_context = "material"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.material is not None

    def draw(self, context):
        mat = context.material
        layout = self.layout
        if mat.node_tree is None:
            layout.prop(mat, "diffuse_color")
            return
        out = next((n for n in mat.node_tree.nodes if n.bl_idname == 'ShaderNodeOutputMaterial' and n.is_active_output),
                   None)
        if out is None:
            layout.label(text="No material output node")
            return
        layout.template_node_view(mat.node_tree, out, out.inputs['Surface'])


classes = (RENDER_PT_lightcuts, VIEWLAYER_PT_lightcuts_passes, DATA_PT_lightcuts_light, WORLD_PT_lightcuts_surface,
           MATERIAL_PT_lightcuts_surface)
_patched = []


def register():
    for c in classes:
        bpy.utils.register_class(c)
    for p in _compat_panels():
        p.COMPAT_ENGINES.add('LIGHTCUTS')
        _patched.append(p)


def unregister():
    for p in _patched:
        p.COMPAT_ENGINES.discard('LIGHTCUTS')
    _patched.clear()
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
