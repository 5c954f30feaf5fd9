"""Panels: the engine's own settings in sub-panels as Cycles groups its own, the light, visibility,
film and material panels a Cycles user knows, and Blender's standard panels for the features the
engine honours (features.py decides which)."""
import bpy

from . import compat, features
from .presets import LIGHTCUTS_PT_quality_presets

#: Object types with surfaces (ray visibility applies to them).
_GEOMETRY = {'MESH', 'CURVE', 'SURFACE', 'META', 'FONT', 'CURVES', 'POINTCLOUD', 'VOLUME'}


def blender_panels():
    """Names of Blender's (and enabled add-ons') panels that select engines by COMPAT_ENGINES."""
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name, None)
        if isinstance(cls, type) and issubclass(cls, bpy.types.Panel) \
                and isinstance(getattr(cls, "COMPAT_ENGINES", None), set) and not name.endswith("lightcuts") \
                and "_lightcuts_" not in name:
            yield name


class LightcutsPanel:
    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'
    COMPAT_ENGINES = {'LIGHTCUTS'}
    lc_feature = None  # the features.py entry this panel belongs to (None: the engine's own settings)

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES and (cls.lc_feature is None or features.honoured(cls.lc_feature))


# --- Render properties ---------------------------------------------------------------------------

class RENDER_PT_lightcuts(LightcutsPanel, bpy.types.Panel):
    bl_label = "Lightcuts"
    bl_context = "render"

    def draw_header_preset(self, _context):
        LIGHTCUTS_PT_quality_presets.draw_panel_header(self.layout)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(context.scene.lightcuts, "integrator")
        layout.operator("lightcuts.compare_cycles", icon='IMAGE_REFERENCE')


class _Sub(LightcutsPanel):
    bl_context = "render"
    bl_parent_id = "RENDER_PT_lightcuts"


def _split(layout):
    layout.use_property_split = True
    layout.use_property_decorate = False
    return layout


class RENDER_PT_lightcuts_sampling(_Sub, bpy.types.Panel):
    bl_label = "Sampling"

    def draw(self, context):
        s = context.scene.lightcuts
        col = _split(self.layout).column()
        col.prop(s, "samples", text="Max Samples" if s.adaptive_threshold > 0 else "Samples")
        sub = col.column(align=True)
        sub.prop(s, "adaptive_threshold")
        row = sub.row()
        row.active = s.adaptive_threshold > 0
        row.prop(s, "adaptive_min_samples")
        sub = col.column(align=True)
        sub.active = s.integrator in {'STOCHASTIC', 'LIGHTCUTS', 'RECONSTRUCTION'}
        sub.prop(s, "error_percent")
        sub.prop(s, "max_cut_size")
        row = col.row()
        row.active = s.integrator == 'REFERENCE'
        row.prop(s, "reference_samples")
        row = col.row()
        row.active = s.integrator in {'STOCHASTIC', 'REFERENCE'}
        row.prop(s, "bsdf_sampling")
        col.prop(s, "seed")


class RENDER_PT_lightcuts_lights(_Sub, bpy.types.Panel):
    bl_label = "Lights to Points"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.lightcuts
        col = _split(self.layout).column()
        col.prop(s, "area_light_samples")
        col.prop(s, "soft_light_samples")
        col.prop(s, "emission_samples")
        col = col.column(heading="World")
        col.prop(s, "environment_lights")
        col.prop(s, "environment_resolution")


class RENDER_PT_lightcuts_indirect(_Sub, bpy.types.Panel):
    bl_label = "Indirect"

    def draw_header(self, context):
        self.layout.prop(context.scene.lightcuts, "use_indirect", text="")

    def draw(self, context):
        s = context.scene.lightcuts
        layout = _split(self.layout)
        layout.active = s.use_indirect
        col = layout.column()
        cy = getattr(context.scene, "cycles", None)
        col.prop(s, "use_cycles_bounces")
        sub = col.column(align=True)
        if s.use_cycles_bounces and cy is not None and hasattr(cy, "diffuse_bounces"):
            # The scene's Light Paths, edited here as in Cycles' panel.
            sub.prop(cy, "max_bounces", text="Max Bounces")
            sub.prop(cy, "diffuse_bounces", text="Diffuse")
        else:
            sub.prop(s, "indirect_bounces", text="Bounces")
        col = layout.column()
        col.prop(s, "vpl_count")
        col.prop(s, "vpl_clamp_distance")
        col.prop(s, "vpl_glossy_clamp")


class RENDER_PT_lightcuts_reconstruction(_Sub, bpy.types.Panel):
    bl_label = "Reconstruction"
    bl_options = {'DEFAULT_CLOSED'}

    def draw_header(self, context):
        self.layout.prop(context.scene.lightcuts, "use_reconstruction", text="")

    def draw(self, context):
        s = context.scene.lightcuts
        layout = _split(self.layout)
        layout.active = s.integrator == 'RECONSTRUCTION'
        col = layout.column(heading="Subdivide Blocks")
        col.prop(s, "recon_normal_angle")
        col.prop(s, "recon_depth_ratio")
        col.prop(s, "recon_shadow_difference")
        col = layout.column(heading="Interpolate")
        col.prop(s, "recon_similarity")
        col.prop(s, "recon_glossy_coherence")
        col.prop(s, "recon_min_corners")
        col.prop(s, "recon_verify_fraction")


class RENDER_PT_lightcuts_performance(_Sub, bpy.types.Panel):
    bl_label = "Performance"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        rd = context.scene.render
        layout = _split(self.layout)
        col = layout.column()
        col.prop(rd, "threads_mode")
        sub = col.column(align=True)
        sub.enabled = rd.threads_mode == 'FIXED'
        sub.prop(rd, "threads")
        layout.prop(context.scene.lightcuts, "tile_size")
        layout.prop(rd, "preview_pixel_size", text="Viewport Pixel Size")  # Rendered shading's final resolution


class RENDER_PT_lightcuts_film(LightcutsPanel, bpy.types.Panel):
    bl_label = "Film"
    bl_context = "render"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.lightcuts
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column(heading="Pixel Filter")
        col.prop(s, "pixel_filter", text="Type")
        sub = col.column()
        sub.active = s.pixel_filter == 'BLACKMAN_HARRIS'
        sub.prop(s, "filter_width", text="Width")


class RENDER_PT_lightcuts_film_transparent(LightcutsPanel, bpy.types.Panel):
    bl_label = "Transparent"
    bl_context = "render"
    bl_parent_id = "RENDER_PT_lightcuts_film"
    lc_feature = "film_transparent"

    def draw_header(self, context):
        self.layout.prop(context.scene.render, "film_transparent", text="")

    def draw(self, context):
        self.layout.active = context.scene.render.film_transparent
        self.layout.label(text="Alpha 0 where eye rays leave the scene")


# --- View layer ----------------------------------------------------------------------------------

class VIEWLAYER_PT_lightcuts_passes(LightcutsPanel, bpy.types.Panel):
    bl_label = "Passes"
    bl_context = "view_layer"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        vl = context.view_layer
        col = layout.column(heading="Data")
        col.prop(vl, "use_pass_combined")
        col.prop(vl, "use_pass_z")
        col.prop(vl, "use_pass_normal")
        col.prop(vl, "use_pass_diffuse_color")
        col = layout.column(heading="Lightcuts")
        for name in ("direct", "environment", "indirect", "shadow_rays", "lights", "cut_size", "error", "samples",
                     "reconstruction"):
            col.prop(vl.lightcuts, "use_pass_" + name)


# --- Light data ----------------------------------------------------------------------------------

class DATA_PT_lightcuts_light(LightcutsPanel, bpy.types.Panel):
    """Everything of a light the engine renders (Blender's own light panel draws only the
    Type row for other engines: it is not shown)."""
    bl_label = "Light"
    bl_context = "data"
    lc_feature = "lights"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.light is not None

    def draw(self, context):
        layout = self.layout
        light = context.light
        layout.row().prop(light, "type", expand=True)
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        if compat.light_has(light, "use_temperature"):
            row = col.row(align=True, heading="Temperature")
            row.prop(light, "use_temperature", text="")
            sub = row.row()
            sub.active = light.use_temperature
            sub.prop(light, "temperature", text="")
            col.prop(light, "color", text="Tint" if light.use_temperature else "Color")
        else:
            col.prop(light, "color")
        col.prop(light, "energy")
        if compat.light_has(light, "exposure"):
            col.prop(light, "exposure")
        if compat.light_has(light, "normalize") and light.type == 'AREA':
            col.prop(light, "normalize")
        col = layout.column()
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
        col.prop(light, "use_shadow", text="Cast Shadow")


class DATA_PT_lightcuts_spot(LightcutsPanel, bpy.types.Panel):
    bl_label = "Beam Shape"
    bl_context = "data"
    bl_parent_id = "DATA_PT_lightcuts_light"
    lc_feature = "lights"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.light is not None and context.light.type == 'SPOT'

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        light = context.light
        col = layout.column()
        col.prop(light, "spot_size", text="Angle")
        col.prop(light, "spot_blend", text="Blend", slider=True)
        col.prop(light, "show_cone")


# --- Object --------------------------------------------------------------------------------------

class OBJECT_PT_lightcuts_visibility(LightcutsPanel, bpy.types.Panel):
    bl_label = "Visibility"
    bl_context = "object"
    bl_options = {'DEFAULT_CLOSED'}
    lc_feature = "scene_data"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.object is not None

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        ob = context.object
        col = layout.column()
        col.prop(ob, "hide_select", text="Selectable", toggle=False, invert_checkbox=True)
        col = layout.column(heading="Show In")
        col.prop(ob, "hide_viewport", text="Viewports", toggle=False, invert_checkbox=True)
        col.prop(ob, "hide_render", text="Renders", toggle=False, invert_checkbox=True)
        mask = [p for p, f in (("is_shadow_catcher", "shadow_catcher"), ("is_holdout", "holdout"))
                if features.honoured(f) and hasattr(ob, p)]
        if mask and ob.type in _GEOMETRY:
            col = layout.column(heading="Mask")
            for p in mask:
                col.prop(ob, p)


class OBJECT_PT_lightcuts_ray_visibility(LightcutsPanel, bpy.types.Panel):
    """The ray visibility the engine honours: Camera (eye rays pass through) and Shadow (casts
    no shadow). Diffuse, Glossy, Transmission and Volume Scatter are not drawn: every object
    takes part in indirect light."""
    bl_label = "Ray Visibility"
    bl_context = "object"
    bl_parent_id = "OBJECT_PT_lightcuts_visibility"
    lc_feature = "ray_visibility"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.object is not None and context.object.type in _GEOMETRY

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        ob = context.object
        col = layout.column(heading="Ray Visibility")
        col.prop(ob, "visible_camera", text="Camera", toggle=False)
        col.prop(ob, "visible_shadow", text="Shadow", toggle=False)


# --- World and material --------------------------------------------------------------------------

def _node_view(layout, tree, output_idname, socket):
    out = next((n for n in tree.nodes if n.bl_idname == output_idname and n.is_active_output), None)
    if out is None:
        layout.label(text="No output node")
        return
    layout.template_node_view(tree, out, out.inputs[socket])


class WORLD_PT_lightcuts_surface(LightcutsPanel, bpy.types.Panel):
    bl_label = "Surface"
    bl_context = "world"
    lc_feature = "world"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.world is not None

    def draw(self, context):
        world = context.world
        tree = compat.shader_tree(world)
        if tree is None:
            self.layout.prop(world, "color")
            return
        _node_view(self.layout, tree, 'ShaderNodeOutputWorld', 'Surface')


class WORLD_PT_lightcuts_preview(LightcutsPanel, bpy.types.Panel):
    """The world's thumbnail (Blender has no world preview panel of its own; Cycles' is its add-on's)."""
    bl_label = "Preview"
    bl_context = "world"
    bl_options = {'DEFAULT_CLOSED'}
    lc_feature = "light_preview"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.world is not None

    def draw(self, context):
        self.layout.template_preview(context.world)


class MATERIAL_PT_lightcuts_surface(LightcutsPanel, bpy.types.Panel):
    bl_label = "Surface"
    bl_context = "material"
    lc_feature = "materials"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.material is not None

    def draw(self, context):
        mat = context.material
        tree = compat.shader_tree(mat)
        if tree is None:
            self.layout.prop(mat, "diffuse_color")
            return
        _node_view(self.layout, tree, 'ShaderNodeOutputMaterial', 'Surface')


classes = (RENDER_PT_lightcuts, RENDER_PT_lightcuts_sampling, RENDER_PT_lightcuts_lights, RENDER_PT_lightcuts_indirect,
           RENDER_PT_lightcuts_reconstruction, RENDER_PT_lightcuts_performance, RENDER_PT_lightcuts_film,
           RENDER_PT_lightcuts_film_transparent, VIEWLAYER_PT_lightcuts_passes, DATA_PT_lightcuts_light,
           DATA_PT_lightcuts_spot, OBJECT_PT_lightcuts_visibility, OBJECT_PT_lightcuts_ray_visibility,
           WORLD_PT_lightcuts_preview, WORLD_PT_lightcuts_surface, MATERIAL_PT_lightcuts_surface)
_patched = []


def register():
    for c in classes:
        bpy.utils.register_class(c)
    for name in features.panels_to_show(list(blender_panels())):
        cls = getattr(bpy.types, name)
        # A set of the panel's own: the Cycles add-on's panels share their base class's set, and
        # adding to it would show every Cycles panel.
        own = "COMPAT_ENGINES" in cls.__dict__
        cls.COMPAT_ENGINES = set(cls.COMPAT_ENGINES) | {'LIGHTCUTS'}
        _patched.append((name, own))


def unregister():
    for name, own in _patched:
        cls = getattr(bpy.types, name, None)
        if cls is None:
            continue
        if own:
            cls.COMPAT_ENGINES.discard('LIGHTCUTS')
        else:
            del cls.COMPAT_ENGINES  # the base class's set again
    _patched.clear()
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
