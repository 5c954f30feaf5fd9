"""Read Blender's multilayer EXR files back into numpy (tests and benchmarks)."""
import numpy as np
import OpenEXR


def read_exr(path):
    """{pass name: array (h, w, channels)} from a (multi-part) multilayer EXR."""
    out = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            chans = part.channels
            groups = {}
            for full, ch in chans.items():
                # "ViewLayer.Combined.R" -> pass "Combined", channel "R"; single-layer files: "R"
                bits = full.split(".")
                pname = ".".join(bits[1:-1]) if len(bits) >= 3 else (bits[0] if len(bits) == 2 else "Combined")
                groups.setdefault(pname, {})[bits[-1]] = ch.pixels
            for pname, chs in groups.items():
                order = [c for c in "RGBAXYZ" if c in chs] + sorted(set(chs) - set("RGBAXYZ"))
                out[pname] = np.stack([np.asarray(chs[c], np.float64) for c in order], axis=-1)
    return out
