"""Assemble the border tiles of one still into the full multilayer EXR (the merge task of the
`lightcuts-tiles` job type, farm/flamenco/scripts/lightcuts-tiles.js).

Runs on a Flamenco Worker in the Worker's own Blender, so a farm needs nothing beyond what renders:

    blender -b -y --python merge_tiles.py -- --output OUT.exr --size W H \
        --tile TILE.exr X Y W H [--tile ...]

X, Y, W, H: the tile's pixel rectangle in Blender's render coordinates (origin bottom left, as the
render border). Every part and channel of the tiles is copied unchanged (float32 stays float32)
into an image of W x H pixels; the tiles must cover it exactly once. Prints `Saved: 'OUT.exr'` as
Blender does for a render, so the Worker reports the output.

OpenEXR comes from the Lightcuts extension's bundled wheels, which Blender puts on sys.path once
the extension is installed. The merge itself runs in Blender's Python interpreter (sys.executable)
as a child process with Blender's sys.path, not inside Blender: a Blender linked against a shared
OpenEXR library (Debian's 4.3) dies with SIGBUS when the wheel's OpenEXR module opens a file in
its process (two OpenEXR libraries' symbols in one process).
"""
import argparse
import os
import subprocess
import sys

#: Header entries that describe the tile, not the image: recomputed from the merged pixels.
TILE_KEYS = {"dataWindow", "displayWindow", "channels"}


def parse(argv):
    ap = argparse.ArgumentParser(prog="merge_tiles.py")
    ap.add_argument("--output", required=True)
    ap.add_argument("--size", nargs=2, type=int, required=True, metavar=("W", "H"))
    ap.add_argument("--tile", nargs=5, action="append", required=True, metavar=("EXR", "X", "Y", "W", "H"))
    a = ap.parse_args(argv)
    a.tiles = [(p, *map(int, r)) for p, *r in a.tile]
    return a


def merge(output, size, tiles):
    import numpy as np
    import OpenEXR
    width, height = size
    parts = None  # [(name, header, {channel: full array})] in the first tile's order
    covered = np.zeros((height, width), np.int32)
    for path, x, y, w, h in tiles:
        if x < 0 or y < 0 or w <= 0 or h <= 0 or x + w > width or y + h > height:
            raise SystemExit(f"merge: tile {path} rectangle {x},{y} {w}x{h} is outside the {width}x{height} image")
        if not os.path.exists(path):
            raise SystemExit(f"merge: tile {path} is missing")
        rows = slice(height - y - h, height - y)  # EXR rows run from the top, Blender's y from the bottom
        cols = slice(x, x + w)
        with OpenEXR.File(path, separate_channels=True) as f:
            tile_parts = [(p.name(), p.header, p.channels) for p in f.parts]
            if parts is None:
                parts = [(name, {k: v for k, v in hdr.items() if k not in TILE_KEYS},
                          {c: np.zeros((height, width) + ch.pixels.shape[2:], ch.pixels.dtype)
                           for c, ch in chans.items()})
                         for name, hdr, chans in tile_parts]
            if [n for n, _, _ in tile_parts] != [n for n, _, _ in parts]:
                raise SystemExit(f"merge: tile {path} has other parts than the first tile")
            for (_, _, chans), (_, _, full) in zip(tile_parts, parts):
                if set(chans) != set(full):
                    raise SystemExit(f"merge: tile {path} has other channels than the first tile")
                for c, ch in chans.items():
                    if ch.pixels.shape[:2] != (h, w):
                        raise SystemExit(f"merge: tile {path} is {ch.pixels.shape[1]}x{ch.pixels.shape[0]} pixels, "
                                         f"expected {w}x{h} (render border and crop)")
                    full[c][rows, cols] = ch.pixels
        covered[rows, cols] += 1
    if not (covered == 1).all():
        raise SystemExit(f"merge: the tiles cover {(covered == 0).sum()} pixels zero times and "
                         f"{(covered > 1).sum()} more than once")
    tmp = output + ".part.exr"
    out_parts = [OpenEXR.Part(hdr, {c: np.ascontiguousarray(a) for c, a in full.items()}, name)
                 for name, hdr, full in parts]
    if len(out_parts) == 1:
        name, hdr, full = parts[0]
        out = OpenEXR.File(hdr, {c: np.ascontiguousarray(a) for c, a in full.items()})
    else:
        out = OpenEXR.File(out_parts)
    out.write(tmp)
    os.replace(tmp, output)  # a re-run task never leaves a half-written image behind
    print(f"Saved: '{output}'", flush=True)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    a = parse(argv)
    if "bpy" in sys.modules:  # inside Blender: the same script in Blender's Python, outside Blender
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p), PYTHONNOUSERSITE="1")
        code = subprocess.run([sys.executable, os.path.abspath(__file__), *argv], env=env).returncode
        if code:
            raise SystemExit(f"merge: {os.path.basename(__file__)} exited with code {code}")
        return
    merge(a.output, a.size, a.tiles)


if __name__ == "__main__":
    main()
