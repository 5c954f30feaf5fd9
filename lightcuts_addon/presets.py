"""Quality presets (Render Properties > Lightcuts header), with Blender's preset machinery:
the shipped Preview / Production / Reference files live in presets/lightcuts/quality/ inside
the extension; presets a user adds go to their own scripts folder, as for Cycles' presets."""
import os
import shutil

import bpy
from bl_operators.presets import AddPresetBase
from bl_ui.utils import PresetPanel

SUBDIR = "lightcuts/quality"
_HERE = os.path.dirname(os.path.abspath(__file__))

#: The settings a quality preset stores (what trades time for accuracy; not the passes, the
#: bounce source or the seed).
PRESET_VALUES = [
    "lightcuts.integrator", "lightcuts.error_ratio", "lightcuts.max_cut_size", "lightcuts.samples",
    "lightcuts.adaptive_threshold", "lightcuts.adaptive_min_samples", "lightcuts.reference_samples",
    "lightcuts.area_light_samples", "lightcuts.soft_light_samples", "lightcuts.emission_samples",
    "lightcuts.environment_lights", "lightcuts.environment_resolution", "lightcuts.vpl_count",
]


class LIGHTCUTS_PT_quality_presets(PresetPanel, bpy.types.Panel):
    bl_label = "Quality Presets"
    preset_subdir = SUBDIR
    preset_operator = "script.execute_preset"
    preset_add_operator = "lightcuts.quality_preset_add"
    COMPAT_ENGINES = {'LIGHTCUTS'}


class LIGHTCUTS_OT_quality_preset_add(AddPresetBase, bpy.types.Operator):
    """Add or remove a Lightcuts quality preset"""
    bl_idname = "lightcuts.quality_preset_add"
    bl_label = "Add Quality Preset"
    preset_menu = "LIGHTCUTS_PT_quality_presets"
    preset_defines = ["lightcuts = bpy.context.scene.lightcuts"]
    preset_values = PRESET_VALUES
    preset_subdir = SUBDIR


classes = (LIGHTCUTS_PT_quality_presets, LIGHTCUTS_OT_quality_preset_add)


def shipped_presets():
    d = os.path.join(_HERE, "presets", SUBDIR)
    return sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".py"))


def register():
    for c in classes:
        bpy.utils.register_class(c)
    if hasattr(bpy.utils, "register_preset_path"):  # Blender 4.2+: presets inside the extension
        bpy.utils.register_preset_path(_HERE)
    else:  # older: copy them where Blender looks, without overwriting a user's edit
        target = bpy.utils.user_resource('SCRIPTS', path=os.path.join("presets", SUBDIR), create=True)
        for p in shipped_presets():
            if not os.path.exists(os.path.join(target, os.path.basename(p))):
                shutil.copy2(p, target)


def unregister():
    if hasattr(bpy.utils, "unregister_preset_path"):
        bpy.utils.unregister_preset_path(_HERE)
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
