"""Lightcuts render engine for Blender (Walter et al., SIGGRAPH 2005).

Registered as an extension; the native core `lightcuts_core` and embreex come as
bundled wheels (see blender_manifest.toml)."""
import bpy

from . import engine, operators, presets, properties, ui


def register():
    properties.register()
    bpy.utils.register_class(engine.LightcutsRenderEngine)
    operators.register()
    presets.register()
    ui.register()


def unregister():
    ui.unregister()
    presets.unregister()
    operators.unregister()
    bpy.utils.unregister_class(engine.LightcutsRenderEngine)
    properties.unregister()
