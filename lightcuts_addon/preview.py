"""Preview thumbnails (`bl_use_preview`): materials, lights and worlds rendered in Blender's
preview scenes, small and often many at once (the material list, the asset browser). Each gets
settings fit for a thumbnail, and its world never starts a child process: it is evaluated in
Blender's own process (`export.world_preview.quick_bake`: the cached Cycles bake when there is
one, an environment texture sampled directly, otherwise the world's viewport colour)."""
from .export.world_preview import quick_bake

#: What a thumbnail renders with: one eye ray per pixel, few points per light, a coarse world,
#: no indirect light. (The preview scenes' own lights are a few area lights.)
THUMBNAIL = dict(integrator='LIGHTCUTS', samples=1, area_light_samples=16, soft_light_samples=4,
                 emission_samples=256, environment_lights=64, environment_resolution=256, indirect_bounces=0,
                 bounce_source="thumbnail", error_ratio=0.05, max_cut_size=200, tile_size=256)

#: The world evaluator of thumbnails (export_world's `bake`).
bake = quick_bake


def thumbnail_settings(settings):
    """`settings` (the preview scene's) made fit for a thumbnail."""
    return settings.with_(**THUMBNAIL)
