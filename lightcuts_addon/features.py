"""Which of Blender's features the engine honours, and which panels belong to each.

One table: a panel (Blender's, the Cycles add-on's or the engine's own) is shown for Lightcuts
only when the feature it belongs to is honoured here. Simulating a new feature is flipping its
`honoured` to True (and, for the engine's own rows, drawing them in ui.py under
`features.honoured(...)`); a feature that is not honoured shows no panel, so a user never edits
a setting the engine ignores. tests/test_ui.py checks that every panel Blender shows for
Lightcuts belongs to an honoured feature.

Panels of Blender's bl_ui and the Cycles add-on are named by class. Panels without
COMPAT_ENGINES of their own (e.g. Light Linking under Object > Shading) follow their parent,
so the parent is what the table decides. Panels of a feature that this Blender version does not
have are skipped."""
from dataclasses import dataclass


@dataclass(frozen=True)
class Feature:
    honoured: bool
    what: str  # what the engine does with it (shown in the tests' messages and the README)
    panels: tuple = ()  # Blender's / the Cycles add-on's panels that belong to it


# Panels of object data, physics and the like: what they edit reaches the engine through the
# evaluated depsgraph (geometry, modifiers, particles, custom properties), whatever the engine.
_SCENE_DATA_PANELS = (
    "DATA_PT_context_mesh", "DATA_PT_mesh_attributes", "DATA_PT_customdata", "DATA_PT_remesh",
    "DATA_PT_shape_keys", "DATA_PT_texture_space", "DATA_PT_uv_texture", "DATA_PT_vertex_colors",
    "DATA_PT_vertex_groups", "DATA_PT_mesh_animation", "DATA_PT_custom_props_mesh",
    "DATA_PT_context_curves", "DATA_PT_CURVES_attributes", "DATA_PT_curves_surface", "DATA_PT_curves_animation",
    "DATA_PT_custom_props_curves", "DATA_PT_context_pointcloud", "DATA_PT_pointcloud_attributes",
    "DATA_PT_custom_props_pointcloud", "DATA_PT_context_speaker", "DATA_PT_speaker", "DATA_PT_distance",
    "DATA_PT_cone", "DATA_PT_speaker_animation", "DATA_PT_custom_props_speaker", "DATA_PT_context_volume",
    "DATA_PT_volume_file", "DATA_PT_volume_grids", "DATA_PT_volume_viewport_display",
    "DATA_PT_volume_viewport_display_slicing", "DATA_PT_volume_animation", "DATA_PT_custom_props_volume",
    "OBJECT_PT_custom_props", "EEVEE_MATERIAL_PT_viewport_settings", "NODE_PT_texture_mapping",
    "STRIP_PT_custom_props",
)

#: Panel families that only edit scene data (physics, particles, brush/modifier textures).
SCENE_DATA_PREFIXES = ("PHYSICS_PT_", "PARTICLE_PT_", "TEXTURE_PT_")

FEATURES = {
    # Honoured.
    "scene_data": Feature(True, "geometry, modifiers, physics and particles as the depsgraph evaluates them",
                          _SCENE_DATA_PANELS),
    "camera": Feature(True, "perspective and orthographic cameras, lens, sensor, shift, clipping", (
        "DATA_PT_context_camera", "DATA_PT_camera", "DATA_PT_lens", "DATA_PT_camera_display",
        "DATA_PT_camera_display_composition_guides", "DATA_PT_camera_safe_areas",
        "DATA_PT_camera_safe_areas_center_cut", "DATA_PT_camera_background_image", "DATA_PT_camera_animation",
        "DATA_PT_custom_props_camera", "CAMERA_PT_presets", "CAMERA_PT_safe_areas_presets")),
    "output": Feature(True, "resolution, frame range, file format, metadata, compositing and sequencer", (
        "RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_time_stretching", "RENDER_PT_output",
        "RENDER_PT_output_color_management", "RENDER_PT_output_pixel_density", "RENDER_PT_encoding",
        "RENDER_PT_encoding_audio", "RENDER_PT_encoding_video", "RENDER_PT_stamp", "RENDER_PT_stamp_burn",
        "RENDER_PT_stamp_note", "RENDER_PT_post_processing")),
    "color_management": Feature(True, "view transform and look (Blender applies them); textures converted "
                                      "into the working space with OpenColorIO", (
        "RENDER_PT_color_management", "RENDER_PT_color_management_advanced", "RENDER_PT_color_management_curves",
        "RENDER_PT_color_management_white_balance", "RENDER_PT_color_management_working_space")),
    "simplify": Feature(True, "Simplify > Render (subdivision levels, child particles) through the depsgraph", (
        "RENDER_PT_simplify", "RENDER_PT_simplify_render", "RENDER_PT_simplify_viewport")),
    "view_layers": Feature(True, "view layers, their passes (Lightcuts' own panel) and Use for Rendering", (
        "VIEWLAYER_PT_context_layer", "VIEWLAYER_PT_layer")),
    "world": Feature(True, "the world's surface shader (constant, or baked by Cycles into a map)", (
        "WORLD_PT_context_world", "WORLD_PT_animation", "WORLD_PT_custom_props")),
    "materials": Feature(True, "material slots; Principled (with Alpha), Diffuse, Glossy, Emission, Transparent "
                               "and Holdout surfaces, mixed with Transparent or Holdout; normal and bump maps", (
        "EEVEE_MATERIAL_PT_context_material", "MATERIAL_PT_animation", "MATERIAL_PT_custom_props")),
    "lights": Feature(True, "point, spot (cone and blend), area and sun lights, colour, temperature, exposure", (
        "DATA_PT_context_light", "DATA_PT_light_animation", "DATA_PT_custom_props_light")),
    "film_transparent": Feature(True, "Film > Transparent: alpha 0 where eye rays leave the scene"),
    "ray_visibility": Feature(True, "object ray visibility Camera and Shadow (Diffuse, Glossy, Transmission and "
                                    "Volume Scatter are not used: every object takes part in indirect light)"),
    "holdout": Feature(True, "object and collection holdout (Object > Visibility > Mask), the Holdout shader"),
    "stereoscopy": Feature(True, "stereo views, each eye with its own camera (multi-view: each view's camera "
                                 "position, the active camera's lens)", (
        "RENDER_PT_stereoscopy", "RENDER_PT_output_views", "DATA_PT_camera_stereoscopy")),
    "depth_of_field": Feature(True, "camera depth of field: thin lens, focus distance or object, f-stop, blades, "
                                    "rotation, ratio", (
        "DATA_PT_camera_dof", "DATA_PT_camera_dof_aperture", "CYCLES_CAMERA_PT_dof", "CYCLES_CAMERA_PT_dof_aperture")),
    "mist_pass": Feature(True, "the Mist pass (World > Mist Pass)", ("CYCLES_WORLD_PT_mist",)),
    # Not honoured (yet): no panel.
    "shadow_catcher": Feature(False, "shadow catcher objects"),
    "light_linking": Feature(False, "light and shadow linking (Object > Shading)", ("OBJECT_PT_shading",)),
    "light_groups": Feature(False, "light groups and their passes", (
        "CYCLES_OBJECT_PT_lightgroup", "CYCLES_WORLD_PT_settings_light_group", "CYCLES_RENDER_PT_passes_lightgroups",
        "VIEWLAYER_PT_layer_passes_lightgroups")),
    "motion_blur": Feature(False, "motion blur", (
        "CYCLES_RENDER_PT_motion_blur", "CYCLES_RENDER_PT_motion_blur_curve", "CYCLES_OBJECT_PT_motion_blur")),
    "light_preview": Feature(True, "material, light and world thumbnails, rendered by the engine (preview.py)", (
        "DATA_PT_preview", "MATERIAL_PT_preview")),
    "volumes": Feature(False, "volume objects and volume shaders", ("DATA_PT_volume_render",)),
    "light_probes": Feature(False, "light probes (EEVEE only)", (
        "DATA_PT_context_lightprobe", "DATA_PT_lightprobe", "DATA_PT_lightprobe_display",
        "DATA_PT_lightprobe_parallax", "DATA_PT_lightprobe_visibility")),
    "freestyle": Feature(False, "Freestyle lines", (
        "RENDER_PT_freestyle", "MATERIAL_PT_freestyle_line", "VIEWLAYER_PT_freestyle")),
    "grease_pencil": Feature(False, "grease pencil objects", (
        "RENDER_PT_gpencil", "RENDER_PT_grease_pencil_render", "RENDER_PT_grease_pencil_viewport",
        "RENDER_PT_simplify_greasepencil")),
}

#: Blender panels that draw something the engine's own panels draw in full (ui.py): shown
#: instead of them. DATA_PT_light draws only the Type row for other engines, DATA_PT_spot is a
#: child of EEVEE's light panel, OBJECT_PT_visibility draws Holdout.
REPLACED = {
    "DATA_PT_light": "DATA_PT_lightcuts_light",
    "NODE_DATA_PT_light": "DATA_PT_lightcuts_light",
    "DATA_PT_spot": "DATA_PT_lightcuts_spot",
    "OBJECT_PT_visibility": "OBJECT_PT_lightcuts_visibility",
}


def honoured(name):
    return FEATURES[name].honoured


def feature_of(panel_name):
    """The feature a Blender / Cycles panel belongs to, or None if the table does not know it."""
    for name, f in FEATURES.items():
        if panel_name in f.panels:
            return name
    if panel_name.startswith(SCENE_DATA_PREFIXES):
        return "scene_data"
    if panel_name.startswith("VIEWLAYER_PT_freestyle"):
        return "freestyle"
    return None


def panels_to_show(panel_names):
    """Of `panel_names` (Blender's panels that list COMPAT_ENGINES), those to show for Lightcuts."""
    out = []
    for p in panel_names:
        f = feature_of(p)
        if f is not None and FEATURES[f].honoured and p not in REPLACED:
            out.append(p)
    return out
