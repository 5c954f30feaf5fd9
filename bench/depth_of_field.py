"""Depth of field: lightcuts against reconstruction cuts at many eye samples per pixel (a
benchmark, not a test).

The sample scenes with the camera's depth of field switched on (f/0.5, focus on the scene's
middle: a blur of a few pixels), at N eye samples per pixel: lightcuts (one cut per eye sample)
and reconstruction cuts (cuts at block corners, a reconstruction cut per eye sample). Columns:
shadow rays per eye sample and per pixel, render time, and the error of reconstruction against
lightcuts at the same N (mean and p99 per-pixel relative error).

usage: .venv/bin/python bench/depth_of_field.py [--percent P] [--samples N ...] [--scenes ...]
Writes bench/results/depth_of_field.csv.
"""
import argparse
import csv

import common
import numpy as np

FIELDS = ("scene", "point_lights", "pixels", "samples", "integrator", "shadow_rays_per_eye_ray",
          "shadow_rays_per_pixel", "render_s", "mean_rel_error", "p99_rel_error")


def focus_on_middle(sc):
    """Depth of field on, focused at the distance of the scene's bounding-box centre."""
    cam = sc.camera
    pts = [ob.matrix_world.translation for ob in sc.objects if ob.type == 'MESH']
    centre = sum(pts, type(pts[0])()) / len(pts) if pts else cam.matrix_world.translation
    view = -cam.matrix_world.col[2].xyz.normalized()
    cam.data.dof.use_dof = True
    cam.data.dof.focus_object = None
    cam.data.dof.focus_distance = max(float(view.dot(centre - cam.matrix_world.translation)), 0.1)
    cam.data.dof.aperture_fstop = 0.5


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--percent", type=int, default=25)
    ap.add_argument("--samples", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--scenes", nargs="+", default=["cornell_box", "many_lights", "sun_sky"])
    args = ap.parse_args()
    lc = common.addon()
    rows = []
    for name in args.scenes:
        for spp in args.samples:
            sc = common.open_scene(name, args.percent)
            focus_on_middle(sc)
            imgs = {}
            for integ in ("LIGHTCUTS", "RECONSTRUCTION"):
                img, st, wall = common.render(sc, lc, integrator=integ, samples=spp)
                npix = img.shape[0] * img.shape[1]
                corner = (st.get("reconstruction") or {}).get("corner_shadow_rays", 0)
                rows.append(dict(scene=name, point_lights=st["point_lights"], pixels=npix, samples=spp,
                                 integrator=integ,
                                 shadow_rays_per_eye_ray=round((st["shadow_rays"] - corner) / (npix * spp), 2),
                                 shadow_rays_per_pixel=round(st["shadow_rays"] / npix, 1), render_s=round(wall, 2)))
                imgs[integ] = img
            rel = common.relative_error(imgs["RECONSTRUCTION"], imgs["LIGHTCUTS"])
            rows[-1].update(mean_rel_error=round(float(rel.mean()), 4),
                            p99_rel_error=round(float(np.percentile(rel, 99)), 4))
            for r in rows[-2:]:
                print(r, flush=True)
    common.RESULTS.mkdir(parents=True, exist_ok=True)
    with open(common.RESULTS / "depth_of_field.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print(f"blender {common.bpy.app.version_string}; wrote {common.RESULTS / 'depth_of_field.csv'}")


if __name__ == "__main__":
    main()
