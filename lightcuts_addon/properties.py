"""Settings stored in the .blend: `scene.lightcuts` and `view_layer.lightcuts`."""
import math

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from .settings import DEFAULTS

_R = DEFAULTS.reconstruction


class LightcutsSceneSettings(bpy.types.PropertyGroup):
    integrator: EnumProperty(
        name="Integrator",
        description="How the light of the scene is gathered at each shading point",
        items=[
            ('STOCHASTIC', "Stochastic Lightcuts",
             "A light tree over the emitters themselves (lights, emissive triangles, world regions); per shading "
             "point a cut under the error ratio and one point sampled on an emitter of each cut node (Yuksel "
             "2019): unbiased, noise falls with the samples"),
            ('LIGHTCUTS', "Lightcuts (2005)",
             "Every emitter turned into point lights, light trees and per-pixel cuts under a perceptual error "
             "bound (Walter et al. 2005): deterministic, but the points' error against the real emitters stays"),
            ('RECONSTRUCTION', "Lightcuts + Reconstruction Cuts",
             "Lightcuts at the corners of image blocks (4x4 pixels at most), then every anti-aliasing sample "
             "interpolates the corners' impostor lights where they agree and traces shadow rays only where they "
             "differ (Walter et al. 2005, section 5): many samples per pixel for little more than one lightcut "
             "per block"),
            ('REFERENCE', "Reference",
             "Every emitter at every shading point, Reference Samples points each, a shadow ray each: the "
             "ground truth (slow); converges with the pixel samples"),
            ('POINTS_REFERENCE', "Reference (point lights)",
             "Every point light of the 2005 method at every shading point, with a shadow ray each: what the "
             "2005 cut approximates (slow)"),
        ],
        default=DEFAULTS.integrator,
    )
    error_ratio: FloatProperty(
        name="Error Ratio",
        description="Maximum error of a cluster relative to the pixel's total estimate (Weber's law; 2% in the paper)",
        default=DEFAULTS.error_ratio, min=0.0, soft_max=0.2, precision=3, step=0.1, subtype='FACTOR',
    )
    # The ratio is what is stored (files keep their value); the panels show it as a percentage.
    error_percent: FloatProperty(
        name="Error Ratio",
        description="Maximum error of a cluster relative to the pixel's total estimate (Weber's law; 2% in the paper)",
        subtype='PERCENTAGE', min=0.0, soft_max=20.0, precision=2, step=10,
        get=lambda self: 100.0 * self.error_ratio, set=lambda self, v: setattr(self, "error_ratio", v / 100.0),
    )
    max_cut_size: IntProperty(
        name="Max Cut Size", description="Upper limit on clusters per shading point",
        default=DEFAULTS.max_cut_size, min=1, soft_max=10000,
    )
    adaptive_threshold: FloatProperty(
        name="Noise Threshold",
        description="Adaptive sampling: pixels get eye samples until their estimated relative error (the LC Error "
                    "pass) is below this; 0 = every pixel gets Samples",
        default=DEFAULTS.adaptive_threshold, min=0.0, soft_max=0.2, precision=3, subtype='FACTOR',
    )
    adaptive_min_samples: IntProperty(
        name="Min Samples", description="Adaptive sampling: eye samples every pixel gets first",
        default=DEFAULTS.adaptive_min_samples, min=2, max=4096, soft_max=64,
    )
    reference_samples: IntProperty(
        name="Reference Samples", description="Reference integrator: points per emitter per eye sample",
        default=DEFAULTS.reference_samples, min=1, max=4096, soft_max=64,
    )
    bsdf_sampling: BoolProperty(
        name="BSDF Sampling",
        description="Surfaces also trace directions drawn from their material (the glossy lobe, and a cosine "
                    "direction for the diffuse part where an emitter is near), weighted against the light samples "
                    "by multiple importance sampling: sharp reflections of area lights, spheres, emissive meshes and "
                    "the world, and emitters close to a surface (Stochastic; Reference: the glossy lobe only). Never "
                    "taken when every light is a point or a sun of angle 0",
        default=DEFAULTS.bsdf_sampling,
    )
    samples: IntProperty(
        name="Samples", description="Eye rays per pixel (1 = pixel centre; more = stratified, box filtered)",
        default=DEFAULTS.samples, min=1, max=4096, soft_max=64,
    )
    area_light_samples: IntProperty(
        name="Area Light Points", description="Oriented point lights per area light (stratified over its shape)",
        default=DEFAULTS.area_light_samples, min=1, max=1 << 20, soft_max=4096,
    )
    soft_light_samples: IntProperty(
        name="Soft Light Points",
        description="Points per point/spot light with a radius, and directions per sun with an angle",
        default=DEFAULTS.soft_light_samples, min=1, max=1 << 16, soft_max=1024,
    )
    emission_samples: IntProperty(
        name="Emission Points",
        description="Oriented point lights for all emissive meshes together, placed in proportion to emitted power",
        default=DEFAULTS.emission_samples, min=1, max=1 << 22, soft_max=65536,
    )
    environment_lights: IntProperty(
        name="Environment Lights",
        description="Directional lights for the world (rounded to a power of two): median cut of its map",
        default=DEFAULTS.environment_lights, min=1, max=1 << 16, soft_max=4096,
    )
    environment_resolution: IntProperty(
        name="Environment Map Width",
        description="Width of the equirectangular map Cycles evaluates a non-constant world into",
        default=DEFAULTS.environment_resolution, min=64, max=8192,
    )
    use_indirect: BoolProperty(
        name="Indirect Light",
        description="Simulate indirect light with virtual point lights (instant radiosity); off: direct light only",
        default=DEFAULTS.use_indirect,
    )
    use_cycles_bounces: BoolProperty(
        name="From Light Paths",
        description="Take the bounce count from the scene's Light Paths, as Cycles renders it (min of Max Bounces "
                    "and Diffuse); off: the engine's own Bounces",
        default=DEFAULTS.use_cycles_bounces,
    )
    indirect_bounces: IntProperty(
        name="Indirect Bounces",
        description="Diffuse bounces of indirect light (instant radiosity: virtual point lights); "
                    "0 = direct light only, nothing traced",
        default=DEFAULTS.indirect_bounces, min=0, max=64, soft_max=8,
    )
    vpl_count: IntProperty(
        name="VPLs", description="Virtual point lights to deposit for indirect light (photon paths = VPLs / bounces)",
        default=DEFAULTS.vpl_count, min=1, max=1 << 24, soft_max=1000000,
    )
    vpl_clamp_distance: FloatProperty(
        name="VPL Clamp Distance",
        description="The 1/d^2 of a VPL is clamped at this distance (removes spikes near VPLs and in corners, "
                    "at the cost of some short-range indirect light; smaller with more VPLs)",
        default=DEFAULTS.vpl_clamp_distance, min=0.0, soft_max=1.0, precision=3, subtype='DISTANCE', unit='LENGTH',
    )
    vpl_glossy_clamp: FloatProperty(
        name="VPL Glossy Clamp",
        description="On glossy surfaces the material term of a VPL is clamped at this many times a white diffuse "
                    "surface's (1/pi): a lobe narrower than the patch a VPL stands for would show the VPL itself as "
                    "a highlight. Values below 1 count as 1 (diffuse reflection is never clamped); 0 = off",
        default=DEFAULTS.vpl_glossy_clamp, min=0.0, soft_max=100.0,
    )
    pixel_filter: EnumProperty(
        name="Pixel Filter", description="How the samples of a pixel are weighted",
        items=[('BOX', "Box", "Every sample of the pixel counts the same"),
               ('BLACKMAN_HARRIS', "Blackman-Harris",
                "Blender's default window of Filter Width pixels, evaluated at each sample's offset from the "
                "pixel centre (over the pixel's own samples)")],
        default=DEFAULTS.pixel_filter,
    )
    filter_width: FloatProperty(
        name="Filter Width", description="Width of the Blackman-Harris window in pixels (Blender's default 1.5)",
        default=DEFAULTS.filter_width, min=0.01, soft_max=10.0, subtype='PIXEL',
    )
    recon_similarity: FloatProperty(
        name="Similarity",
        description="Reconstruction cuts interpolate a cluster when its impostor intensities at the block corners "
                    "differ by less than this fraction (otherwise recurse or shoot a shadow ray)",
        default=_R.similarity, min=0.0, soft_max=2.0, subtype='FACTOR',
    )
    recon_glossy_coherence: FloatProperty(
        name="Glossy Coherence",
        description="Glossy samples interpolate only clusters whose lights lie in a narrow cone (length of the "
                    "mean direction at least this); 1 = never interpolate on glossy surfaces",
        default=_R.glossy_coherence, min=0.0, max=1.0, subtype='FACTOR',
    )
    recon_normal_angle: FloatProperty(
        name="Normal Angle", description="Blocks are subdivided where normals differ by more than this",
        default=math.radians(_R.normal_angle), min=0.0, max=math.pi, subtype='ANGLE',
    )
    recon_depth_ratio: FloatProperty(
        name="Depth Ratio",
        description="Blocks are subdivided where a point lies off another's tangent plane by more than this "
                    "fraction of its distance (silhouettes, steps between parallel surfaces)",
        default=_R.depth_ratio, min=0.0, soft_max=1.0, subtype='FACTOR',
    )
    recon_shadow_difference: FloatProperty(
        name="Shadow Difference",
        description="Blocks are subdivided where the corners' visible fractions (shadowed over unshadowed "
                    "lightcut estimate) differ by more than this",
        default=_R.shadow_difference, min=0.0, max=1.0, subtype='FACTOR',
    )
    recon_min_corners: IntProperty(
        name="Min Corners",
        description="An eye sample is reconstructed from its block's corner samples only when at least this many "
                    "are compatible with it (same material, normal and surface); otherwise it gets its own "
                    "lightcut. 4 never extrapolates past the corners (silhouettes, creases); fewer is faster",
        default=_R.min_corners, min=1, max=4,
    )
    recon_verify_fraction: FloatProperty(
        name="Verify Fraction",
        description="An interpolated cluster carrying more than this fraction of a sample's light still gets one "
                    "shadow ray from the sample, so that a shadow thinner than a block that misses its corners "
                    "is kept (0 = every interpolated cluster, 1 = none: plain interpolation)",
        default=_R.verify_fraction, min=0.0, max=1.0, subtype='FACTOR',
    )
    use_reconstruction: BoolProperty(
        name="Reconstruction Cuts",
        description="Lightcuts + Reconstruction Cuts (the integrator): lightcuts at block corners, interpolated "
                    "for every anti-aliasing sample",
        get=lambda self: self.integrator == 'RECONSTRUCTION',
        set=lambda self, v: setattr(self, "integrator", 'RECONSTRUCTION' if v else
                                    ('LIGHTCUTS' if self.integrator == 'RECONSTRUCTION' else self.integrator)),
    )
    seed: IntProperty(name="Seed", description="Seed for light sampling and stratification", default=DEFAULTS.seed,
                      min=0)
    tile_size: IntProperty(
        name="Tile Size", description="Pixels per tile side; each finished tile appears in the image",
        default=DEFAULTS.tile_size, min=8, max=4096,
    )


class LightcutsViewLayerSettings(bpy.types.PropertyGroup):
    use_pass_direct: BoolProperty(name="Direct", description="LC Direct: light from Blender lights and emissive meshes",
                                  default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_environment: BoolProperty(name="Environment",
                                       description="LC Environment: light from the world, sky and sun",
                                       default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_indirect: BoolProperty(name="Indirect", description="LC Indirect: light from virtual point lights "
                                    "(instant radiosity), every bounce",
                                    default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_shadow_rays: BoolProperty(name="Shadow Rays", description="LC Shadow Rays: shadow rays traced per pixel",
                                       default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_lights: BoolProperty(name="Lights", description="LC Lights: point lights evaluated per pixel",
                                  default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_reconstruction: BoolProperty(
        name="Reconstruction",
        description="LC Reconstruction: fractions of light-tree nodes the reconstruction cuts interpolated (R), "
                    "discarded (G), recursed into (B) and traced a shadow ray to (A), per pixel",
        default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_error: BoolProperty(
        name="Error", description="LC Error: each pixel's estimated relative error (twice the standard error of its "
        "samples over their mean, about a 95% bound; 1 where one sample cannot tell; the 2005 cut adds its "
        "error ratio)",
        default=True, update=lambda self, ctx: _passes_changed(ctx))
    use_pass_samples: BoolProperty(name="Samples", description="LC Samples: eye samples each pixel got",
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
