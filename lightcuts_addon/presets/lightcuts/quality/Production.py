import bpy

lightcuts = bpy.context.scene.lightcuts
lightcuts.integrator = 'STOCHASTIC'
lightcuts.error_ratio = 0.02
lightcuts.max_cut_size = 1000
lightcuts.samples = 512
lightcuts.adaptive_threshold = 0.02
lightcuts.adaptive_min_samples = 16
lightcuts.reference_samples = 1
lightcuts.area_light_samples = 64
lightcuts.soft_light_samples = 16
lightcuts.emission_samples = 1024
lightcuts.environment_lights = 256
lightcuts.environment_resolution = 1024
lightcuts.vpl_count = 10000
