import bpy

lightcuts = bpy.context.scene.lightcuts

lightcuts.integrator = 'RECONSTRUCTION'
lightcuts.error_ratio = 0.02
lightcuts.max_cut_size = 1000
lightcuts.samples = 5
lightcuts.area_light_samples = 64
lightcuts.soft_light_samples = 16
lightcuts.emission_samples = 1024
lightcuts.environment_lights = 256
lightcuts.environment_resolution = 1024
lightcuts.vpl_count = 10000
