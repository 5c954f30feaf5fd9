"""Indirect light benchmark: the Cornell box with 3 diffuse bounces at 128x128, Lightcuts
with 10k, 100k and 500k VPLs (clamp 0.05 m): shadow rays per pixel, VPL tracing, tree and
total time, and the error against Cycles rendered here with the same bounces (512 spp).

    .venv/bin/python bench/indirect.py            # -> bench/results/indirect.csv
"""
import csv
import sys

import common as C
import numpy as np

RES, BOUNCES, CLAMP = 128, 3, 0.05
COUNTS = [int(x) for x in sys.argv[1:]] or [10_000, 100_000, 500_000]


def scene():
    sc = C.open_scene("cornell_box")
    sc.render.resolution_x = sc.render.resolution_y = RES
    return sc


def main():
    lc = C.addon()
    import bpy  # noqa: F401
    sys.path.insert(0, str(C.ROOT / "tests"))
    import scenes as S
    ref = S.rgb(S.render_cycles(scene(), samples=512, bounces=BOUNCES))
    rows = []
    for n in COUNTS:
        img, st, wall = C.render(scene(), lc, integrator='LIGHTCUTS', indirect_bounces=BOUNCES, vpl_count=n,
                                 vpl_clamp_distance=CLAMP)
        rel = C.relative_error(img, ref)
        row = dict(vpls=st["vpls"], photon_paths=st["vpl_paths"], point_lights=st["point_lights"],
                   shadow_rays_per_pixel=round(st["shadow_rays_per_pixel"], 1),
                   vpl_seconds=round(st["vpl_seconds"], 3), tree_seconds=round(st["tree_seconds"], 3),
                   render_seconds=round(st["render_seconds"], 2), wall_seconds=round(wall, 2),
                   mean_error=round(float(img.mean() / ref.mean() - 1.0), 4),
                   median_pixel_error=round(float(np.median(rel)), 4))
        print(row, flush=True)
        rows.append(row)
    out = C.RESULTS / "indirect.csv"
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("wrote", out)


if __name__ == "__main__":
    main()
