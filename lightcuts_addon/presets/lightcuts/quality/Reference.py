import bpy

lightcuts = bpy.context.scene.lightcuts
lightcuts.integrator = 'REFERENCE'
lightcuts.error_ratio = 0.02
lightcuts.max_cut_size = 1000
lightcuts.samples = 256
lightcuts.adaptive_threshold = 0.0
lightcuts.adaptive_min_samples = 16
lightcuts.reference_samples = 4
lightcuts.area_light_samples = 256
lightcuts.soft_light_samples = 64
lightcuts.emission_samples = 4096
lightcuts.environment_lights = 1024
lightcuts.environment_resolution = 2048
lightcuts.vpl_count = 10000
