"""Read Blender's multilayer EXR files back into numpy (tests and benchmarks): the add-on's
own reader, `lightcuts_addon/exr.py`, loaded by path (it needs neither bpy nor the add-on)."""
import importlib.util
import pathlib

_spec = importlib.util.spec_from_file_location(
    "lightcuts_exr", pathlib.Path(__file__).resolve().parent.parent / "lightcuts_addon" / "exr.py")
_exr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_exr)

read_exr = _exr.read_exr
