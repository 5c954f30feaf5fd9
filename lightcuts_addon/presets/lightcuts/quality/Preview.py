import bpy

lightcuts = bpy.context.scene.lightcuts
lightcuts.integrator = 'STOCHASTIC'
lightcuts.error_ratio = 0.05
lightcuts.max_cut_size = 200
lightcuts.samples = 16
lightcuts.adaptive_threshold = 0.1
lightcuts.adaptive_min_samples = 4
lightcuts.reference_samples = 1
lightcuts.area_light_samples = 16
lightcuts.soft_light_samples = 4
lightcuts.emission_samples = 256
lightcuts.environment_lights = 64
lightcuts.environment_resolution = 512
lightcuts.vpl_count = 2000
