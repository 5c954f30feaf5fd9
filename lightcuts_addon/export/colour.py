"""Colour spaces: image texels into the scene's working space, as Cycles converts them, with
OpenColorIO (the bundled PyOpenColorIO wheel) and Blender's own configuration.

- The working space is the file's (Blender 5.0+: Linear Rec.709, Linear Rec.2020 or ACEScg, per
  .blend) or, before 5.0, the configuration's scene_linear role.
- The configuration is the one Blender uses: $OCIO when set, else Blender's
  datafiles/colormanagement/config.ocio.
- Byte images hold values encoded in their own colour space and are converted; float images are
  already in the working space (Blender converts them when it loads them); Non-Color data is
  never converted.
- sRGB into Linear Rec.709 is the sRGB curve, computed here exactly as before (and as Cycles'
  own fast path does), so such renders are bit-identical with and without OpenColorIO."""
import functools
import os

import numpy as np

REC709 = "Linear Rec.709"
DATA_SPACES = {"Non-Color", "Raw", "Generic Data", "Data"}


def srgb_to_linear(c):
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def config_path():
    import bpy
    env = os.environ.get("OCIO")
    if env:
        return env
    return os.path.join(bpy.utils.system_resource('DATAFILES', path="colormanagement"), "config.ocio")


@functools.lru_cache(maxsize=4)
def _config(path):
    import PyOpenColorIO as ocio
    return ocio.Config.CreateFromFile(path)


def ocio_error():
    """Why OpenColorIO cannot be used here, or None."""
    try:
        _config(config_path())
    except ImportError as e:
        return f"OpenColorIO (PyOpenColorIO) is not available ({e})"
    except Exception as e:  # noqa: BLE001 (any failure to read the configuration is reported)
        return f"the OpenColorIO configuration {config_path()} cannot be read ({e})"
    return None


def working_space():
    """The name of the scene's working (scene-linear) colour space."""
    import bpy
    cs = getattr(bpy.data, "colorspace", None)
    name = getattr(cs, "working_space", None)
    if name:
        return name
    if ocio_error() is None:
        cfg = _config(config_path())
        role = cfg.getRoleColorSpace("scene_linear") if hasattr(cfg, "getRoleColorSpace") else None
        if role:
            return role
        space = cfg.getColorSpace("scene_linear")
        if space is not None:
            return space.getName()
    return REC709


@functools.lru_cache(maxsize=64)
def _processor(path, src, dst):
    return _config(path).getProcessor(src, dst).getDefaultCPUProcessor()


def to_working_space(rgb, space, what):
    """(rgb (..., 3) float32 in the working space, warning or None) of byte-image values `rgb`
    encoded in colour space `space`; `what` names the image in the warning."""
    dst = working_space()
    if space in DATA_SPACES or space == dst:
        return np.asarray(rgb, np.float32), None
    if space == "sRGB" and dst == REC709:
        return srgb_to_linear(rgb), None
    err = ocio_error()
    if err is None and _config(config_path()).getColorSpace(space) is None:
        err = f"colour space '{space}' is not in the OpenColorIO configuration"
    if err is not None:
        out = srgb_to_linear(rgb) if space != REC709 else np.asarray(rgb, np.float32)
        return out, f"{what}: {err}; read as {'sRGB' if space != REC709 else REC709}, not converted to {dst}"
    out = np.ascontiguousarray(rgb, np.float32).reshape(-1, 3).copy()
    _processor(config_path(), space, dst).applyRGB(out)
    return out.reshape(np.shape(rgb)), None
