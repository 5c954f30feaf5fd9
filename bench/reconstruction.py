"""Reconstruction cuts against lightcuts-only (a benchmark, not a test).

Per sample scene (engine renders) and on a 500,000-light scene (the many_lights city with
synthetic point and spot lights, driven through pipeline.Renderer like
accuracy_vs_time.py's scaling): lightcuts-only at 1 and at N eye rays per pixel, and
lightcuts + reconstruction cuts at N (equal anti-aliasing). Columns: eye rays per pixel
(anti-aliasing samples, plus corner samples for reconstruction), shadow rays per eye ray
(reconstruction: excluding the corner lightcuts) and per pixel (everything), image time,
the fractions of node decisions, and the error against lightcuts-only at the same N.

usage: .venv/bin/python bench/reconstruction.py [--percent P] [--samples N] [--lights L] [--big-pixels X]
Writes bench/results/reconstruction.csv.
"""
import argparse
import csv
import time

import common
import numpy as np

FIELDS = ("scene", "point_lights", "pixels", "integrator", "samples", "eye_rays_per_pixel", "shadow_rays_per_eye_ray",
          "shadow_rays_per_pixel", "render_s", "mean_rel_error", "p99_rel_error", "interpolated", "discarded",
          "recursed", "shadow_rayed", "own_lightcut_eye_rays")


def row_of(scene, lights, npix, integ, spp, wall, shadow_rays, eye_rays, recon=None):
    r = dict(scene=scene, point_lights=lights, pixels=npix, integrator=integ, samples=spp,
             eye_rays_per_pixel=round(eye_rays / npix, 3),
             shadow_rays_per_eye_ray=round((shadow_rays - (recon or {}).get("corner_shadow_rays", 0))
                                           / (npix * spp), 2),
             shadow_rays_per_pixel=round(shadow_rays / npix, 2), render_s=round(wall, 3))
    for k in ("interpolated", "discarded", "recursed", "shadow_rayed", "own_lightcut_eye_rays"):
        if recon:
            r[k] = round(recon[k], 4)
    return r


def errors(row, img, ref):
    rel = common.relative_error(img, ref)
    row["mean_rel_error"] = round(float(rel.mean()), 5)
    row["p99_rel_error"] = round(float(np.percentile(rel, 99)), 5)


def sample_scenes(lc, percent, spp):
    rows = []
    for name in ("cornell_box", "spot_and_sun", "many_lights", "hdri_objects", "sun_sky"):
        sc = common.open_scene(name, percent)
        npix = sc.render.resolution_x * sc.render.resolution_y * percent // 100 * percent // 100
        imgs = {}
        for integ, n in (("LIGHTCUTS", 1), ("LIGHTCUTS", spp), ("RECONSTRUCTION", spp)):
            img, st, wall = common.render(sc, lc, integrator=integ, samples=n)
            npix = img.shape[0] * img.shape[1]
            rec = st.get("reconstruction")
            eye = npix * n + (rec["corners"] if rec else 0)
            r = row_of(name, st["point_lights"], npix, integ, n, wall, st["shadow_rays"], eye, rec)
            imgs[(integ, n)] = img
            rows.append(r)
        errors(rows[-1], imgs[("RECONSTRUCTION", spp)], imgs[("LIGHTCUTS", spp)])
        for r in rows[-3:]:
            print(r, flush=True)
    return rows


def big_scene(lc, n_lights, pixels, spp):
    import accuracy_vs_time as avt
    import bpy
    sc = common.open_scene("many_lights")
    mesh = lc.export.mesh.export_meshes(bpy.context.evaluated_depsgraph_get())
    aspect = sc.render.resolution_x / sc.render.resolution_y
    w = int(round(np.sqrt(pixels * aspect)))
    h = int(round(pixels / w))
    lx = avt.synthetic_lights(lc, n_lights, np.random.default_rng(5))
    rows, imgs = [], {}
    for integ, n in (("LIGHTCUTS", 1), ("LIGHTCUTS", spp), ("RECONSTRUCTION", spp)):
        r = lc.pipeline.Renderer(lc.pipeline.SceneArrays(mesh, lx), lc.settings.Settings(integrator=integ))
        # 64-pixel tiles as the engine renders them (bounds the corners and impostors in flight).
        out = np.zeros((h, w, 3), np.float32)
        t0 = time.perf_counter()
        for ty in range(0, h, 64):
            for tx in range(0, w, 64):
                tw, th = min(64, w - tx), min(64, h - ty)
                cam = lc.export.camera.camera_rays(sc, sc.camera, w, h, (tx, ty, tw, th), spp=n)
                res = r.render(cam, tw * th, n, width=tw)
                out[ty:ty + th, tx:tx + tw] = res.combined[:, :3].reshape(th, tw, 3)
        wall = time.perf_counter() - t0
        st = r.stats
        rec = None
        if integ == "RECONSTRUCTION":
            rec = st.reconstruction.summary(st.shadow_rays, w * h, n)
        r.close()
        rows.append(row_of(f"city_{n_lights // 1000}k", n_lights, w * h, integ, n, wall, st.shadow_rays, st.eye_rays,
                           rec))
        imgs[(integ, n)] = out
        print(rows[-1], flush=True)
    errors(rows[-1], imgs[("RECONSTRUCTION", spp)], imgs[("LIGHTCUTS", spp)])
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--percent", type=int, default=50)
    ap.add_argument("--samples", type=int, default=5)
    ap.add_argument("--lights", type=int, default=500_000)
    ap.add_argument("--big-pixels", type=int, default=96 * 64)
    a = ap.parse_args()
    lc = common.addon()
    rows = sample_scenes(lc, a.percent, a.samples) + big_scene(lc, a.lights, a.big_pixels, a.samples)
    path = common.RESULTS / "reconstruction.csv"
    with open(path, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=FIELDS)
        wr.writeheader()
        wr.writerows(rows)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
