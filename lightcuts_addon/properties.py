"""Settings stored in the .blend: `scene.lightcuts` and `view_layer.lightcuts`."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty


class LightcutsSceneSettings(bpy.types.PropertyGroup):
    integrator: EnumProperty(
        name="Integrator",
        description="How the point lights are summed at each shading point",
        items=[
            ('LIGHTCUTS', "Lightcuts",
             "Light trees and per-pixel cuts under a perceptual error bound (Walter et al. 2005)"),
            ('REFERENCE', "Reference", "Every point light at every shading point, with a shadow ray each (exact, slow)"),
        ],
        default='LIGHTCUTS',
    )
    error_ratio: FloatProperty(
        name="Error Ratio",
        description="Maximum error of a cluster relative to the pixel's total estimate (Weber's law; 2% in the paper)",
        default=0.02, min=0.0, soft_max=0.2, precision=3, step=0.1, subtype='FACTOR',
    )
    max_cut_size: IntProperty(
        name="Max Cut Size", description="Upper limit on clusters per shading point",
        default=1000, min=1, soft_max=10000,
    )
    samples: IntProperty(
        name="Samples", description="Eye rays per pixel (1 = pixel centre; more = stratified, box filtered)",
        default=1, min=1, max=4096, soft_max=64,
    )
    area_light_samples: IntProperty(
        name="Area Light Points", description="Oriented point lights per area light (stratified over its shape)",
        default=64, min=1, max=1 << 20, soft_max=4096,
    )
    soft_light_samples: IntProperty(
        name="Soft Light Points",
        description="Points per point/spot light with a radius, and directions per sun with an angle",
        default=16, min=1, max=1 << 16, soft_max=1024,
    )
    emission_samples: IntProperty(
        name="Emission Points",
        description="Oriented point lights for all emissive meshes together, placed in proportion to emitted power",
        default=1024, min=1, max=1 << 22, soft_max=65536,
    )
    environment_lights: IntProperty(
        name="Environment Lights",
        description="Directional lights for the world (rounded to a power of two): median cut of its map",
        default=256, min=1, max=1 << 16, soft_max=4096,
    )
    environment_resolution: IntProperty(
        name="Environment Map Width",
        description="Width of the equirectangular map Cycles evaluates a non-constant world into",
        default=1024, min=64, max=8192,
    )
    seed: IntProperty(name="Seed", description="Seed for light sampling and stratification", default=0, min=0)
    tile_size: IntProperty(
        name="Tile Size", description="Pixels per tile side; each finished tile appears in the image",
        default=64, min=8, max=4096,
    )
    threads: IntProperty(name="Threads", description="Ray tracing threads (0 = all cores)", default=0, min=0, max=1024)


class LightcutsViewLayerSettings(bpy.types.PropertyGroup):
    use_pass_direct: BoolProperty(name="Direct", description="LC Direct: light from Blender lights and emissive meshes",
                                  default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_environment: BoolProperty(name="Environment", description="LC Environment: light from the world, sky and sun",
                                       default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_shadow_rays: BoolProperty(name="Shadow Rays", description="LC Shadow Rays: shadow rays traced per pixel",
                                       default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_lights: BoolProperty(name="Lights", description="LC Lights: point lights evaluated per pixel",
                                  default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_cut_size: BoolProperty(name="Cut Size", description="LC Cut Size: nodes in the lightcut per pixel",
                                    default=True, update=lambda self, ctx: _passes_changed(ctx))


def _passes_changed(context):
    # Re-run the engine's update_render_passes so the Render Layers node shows the sockets.
    if context is not None and getattr(context, "view_layer", None) is not None:
        context.view_layer.update_render_passes()


classes = (LightcutsSceneSettings, LightcutsViewLayerSettings)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.lightcuts = PointerProperty(type=LightcutsSceneSettings)
    bpy.types.ViewLayer.lightcuts = PointerProperty(type=LightcutsViewLayerSettings)


def unregister():
    del bpy.types.ViewLayer.lightcuts
    del bpy.types.Scene.lightcuts
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
