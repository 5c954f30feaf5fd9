"""Blender scene -> numpy arrays. Nothing here knows about Lightcuts.

Each module reads one part of the evaluated depsgraph and returns plain arrays
(float32 positions, int32 indices, ...) plus human-readable warnings.
"""
