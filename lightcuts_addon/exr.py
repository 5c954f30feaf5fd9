"""Reading EXR files: Blender's multilayer renders (tests, benchmarks, the comparison with
Cycles) and the single-layer world bake. The one EXR reader of the project (numpy and
OpenEXR only, no bpy: tools/exr_io.py loads this file by path)."""
import numpy as np


def read_exr(path, dtype=np.float64):
    """{pass name: array (h, w, channels)} of a (multi-part) multilayer EXR, row 0 = top.
    Channels "ViewLayer.Combined.R" become pass "Combined"; a single-layer file's "R", "G",
    "B", "A" become "Combined". Channels are ordered RGBA, then XYZ, then the rest."""
    import OpenEXR
    out = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            groups = {}
            for full, ch in part.channels.items():
                bits = full.split(".")
                pname = ".".join(bits[1:-1]) if len(bits) >= 3 else (bits[0] if len(bits) == 2 else "Combined")
                groups.setdefault(pname, {})[bits[-1]] = ch.pixels
            for pname, chs in groups.items():
                order = [c for c in "RGBAXYZ" if c in chs] + sorted(set(chs) - set("RGBAXYZ"))
                out[pname] = np.stack([np.asarray(chs[c], dtype) for c in order], axis=-1)
    return out


def read_rgb(path):
    """(h, w, 3) float32 RGB of a single-layer EXR (the world bake), row 0 = top."""
    return np.ascontiguousarray(read_exr(path, np.float32)["Combined"][..., :3])
