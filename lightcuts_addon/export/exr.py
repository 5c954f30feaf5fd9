"""Reading EXR files written by Cycles (the world bake)."""
import numpy as np


def read_rgb(path):
    """(h, w, 3) float32 of a single-layer RGB(A) EXR, row 0 = top."""
    import OpenEXR
    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = f.parts[0].channels
        def get(c):
            for k, v in ch.items():
                if k == c or k.endswith("." + c):
                    return np.asarray(v.pixels, np.float32)
            raise KeyError(c)
        return np.ascontiguousarray(np.stack([get("R"), get("G"), get("B")], -1))
