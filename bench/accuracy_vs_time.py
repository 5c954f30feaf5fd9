"""What accuracy costs in time (a benchmark, not a test).

1. On each sample scene, the reference render and lightcut renders for error ratios
   {0.5, 1, 2, 5, 10}% and max cut sizes {100, 1000, 10000}: render time, shadow rays per
   pixel, mean and 99th-percentile per-pixel relative error against the reference, and the
   time embreex alone needs for the same shadow rays.
2. Light-count scaling: 1k to 1M point and spot lights over the many_lights geometry:
   shadow rays per pixel and time against the light count (error against the reference
   where the reference is affordable).

usage: .venv/bin/python bench/accuracy_vs_time.py [--percent N] [--scaling-pixels N] [--quick]
Writes bench/results/accuracy_vs_time.csv, light_scaling.csv and the two PNG plots.
"""
import argparse
import csv
import time

import common
import numpy as np

RATIOS = (0.005, 0.01, 0.02, 0.05, 0.1)
MAX_CUTS = (100, 1000, 10000)


def sweep(lc, name, percent, ratios, max_cuts):
    sc = common.open_scene(name, percent)
    ref, ref_st, ref_wall = common.render(sc, lc, integrator='POINTS_REFERENCE')
    rows = [dict(scene=name, integrator="POINTS_REFERENCE", error_ratio=0.0, max_cut_size=0,
                 point_lights=ref_st["point_lights"],
                 render_s=round(ref_wall, 3), shadow_rays_per_pixel=round(ref_st["shadow_rays_per_pixel"], 2),
                 mean_rel_error=0.0, p99_rel_error=0.0, max_rel_error=0.0, time_over_embreex_alone="")]
    for mc in max_cuts:
        for r in ratios:
            with common.recorded_shadow_rays(lc) as batches:
                img, st, wall = common.render(sc, lc, integrator='LIGHTCUTS', error_ratio=r, max_cut_size=mc)
            per_ray = common.embree_alone_seconds_per_ray(lc, batches)
            rel = common.relative_error(img, ref)
            rows.append(dict(
                scene=name, integrator="LIGHTCUTS", error_ratio=r, max_cut_size=mc, point_lights=st["point_lights"],
                render_s=round(wall, 3), shadow_rays_per_pixel=round(st["shadow_rays_per_pixel"], 2),
                mean_rel_error=round(float(rel.mean()), 5), p99_rel_error=round(float(np.percentile(rel, 99)), 5),
                max_rel_error=round(float(rel.max()), 5),
                time_over_embreex_alone=round(wall / max(st["shadow_rays"], 1) / per_ray, 3)
                if st["shadow_rays"] else ""))
            print(rows[-1], flush=True)
    return rows


def synthetic_lights(lc, n, rng):
    """n point (80%) and spot (20%) lights in the streets of many_lights, total power fixed."""
    lights = lc.export.lights
    kind = np.zeros(n, np.uint8)
    x = rng.uniform(-11, 11, n)
    y = rng.uniform(-11, 11, n)
    snap_x = rng.random(n) < 0.5
    x = np.where(snap_x, (np.round(x / 2.4 - 0.5) + 0.5) * 2.4, x)
    y = np.where(~snap_x, (np.round(y / 2.4 - 0.5) + 0.5) * 2.4, y)
    pos = np.column_stack([x, y, rng.uniform(0.3, 4.0, n)]).astype(np.float32)
    spot = rng.random(n) < 0.2
    axis = np.tile(np.float32([0, 0, -1]), (n, 1))
    cos_half = np.where(spot, np.cos(rng.uniform(0.25, 0.75, n)), lights.NO_SPOT_COS).astype(np.float32)
    smooth = np.where(spot, 1.0 / ((1.0 - cos_half) * 0.3), lights.NO_SPOT_SMOOTH).astype(np.float32)
    inten = (rng.uniform(0.3, 1.0, (n, 3)) * (12000.0 / n) / (4 * np.pi)).astype(np.float32)
    return lights.LightExport(kind, pos, axis, inten, cos_half, smooth, np.ones(n, bool))


def scaling(lc, counts, pixels, reference_up_to):
    import bpy
    sc = common.open_scene("many_lights")
    dg = bpy.context.evaluated_depsgraph_get()
    mesh = lc.export.mesh.export_meshes(dg)
    aspect = sc.render.resolution_x / sc.render.resolution_y
    w = int(round(np.sqrt(pixels * aspect)))
    h = int(round(pixels / w))
    rng = np.random.default_rng(5)
    rows = []
    for n in counts:
        lx = synthetic_lights(lc, n, rng)
        row = dict(point_lights=n, pixels=w * h)
        imgs = {}
        for integ in (["LIGHTCUTS", "POINTS_REFERENCE"] if n <= reference_up_to else ["LIGHTCUTS"]):
            cam = lc.export.camera.camera_rays(sc, sc.camera, w, h, (0, 0, w, h))
            t0 = time.perf_counter()
            r = lc.pipeline.Renderer(lc.pipeline.SceneArrays(mesh, lx), lc.settings.Settings(integrator=integ))
            build = time.perf_counter() - t0
            with common.recorded_shadow_rays(lc) as batches:
                t0 = time.perf_counter()
                out = r.render(cam, w * h, 1)
                wall = time.perf_counter() - t0
            r.close()
            per_ray = common.embree_alone_seconds_per_ray(lc, batches)
            imgs[integ] = out.combined[:, :3]
            key = integ.lower()
            row[f"{key}_render_s"] = round(wall, 3)
            row[f"{key}_setup_s"] = round(build, 3)
            row[f"{key}_shadow_rays_per_pixel"] = round(r.stats.shadow_rays / (w * h), 2)
            row[f"{key}_time_over_embreex_alone"] = round(wall / max(r.stats.shadow_rays, 1) / per_ray, 3)
        if "POINTS_REFERENCE" in imgs:
            rel = common.relative_error(imgs["LIGHTCUTS"][None], imgs["POINTS_REFERENCE"][None])
            row["mean_rel_error"] = round(float(rel.mean()), 5)
            row["p99_rel_error"] = round(float(np.percentile(rel, 99)), 5)
        rows.append(row)
        print(row, flush=True)
    return rows


def heightfield_mesh(lc, n_side, size=24.0, seed=9):
    """A displaced grid of 2 * n_side^2 triangles (a terrain), as a MeshExport."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-size / 2, size / 2, n_side + 1)
    X, Y = np.meshgrid(x, x)
    Z = 0.3 * np.sin(X * 1.3) * np.cos(Y * 0.9) + 0.05 * rng.standard_normal(X.shape)
    verts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]).astype(np.float32)
    i = np.arange(n_side)
    a = (i[None, :] + (n_side + 1) * i[:, None]).ravel()
    tris = np.concatenate([np.column_stack([a, a + 1, a + n_side + 2]),
                           np.column_stack([a, a + n_side + 2, a + n_side + 1])])
    tris = tris.astype(np.int32)
    v0, v1, v2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    ng = np.cross(v1 - v0, v2 - v0)
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    t = len(tris)
    mx = lc.export.mesh
    return mx.MeshExport(
        vertices=verts, triangles=tris, corner_normals=np.repeat(ng[:, None, :], 3, axis=1).astype(np.float32),
        uvs=np.zeros((t, 3, 2), np.float32), material=np.zeros(t, np.int32), albedo=np.float32([[0.6, 0.6, 0.6]]),
        emission=np.zeros((1, 3), np.float32), material_kind=np.zeros(1, np.uint8),
        material_params=np.zeros((1, 11), np.float32), visible_camera=np.ones(t, bool), casts_shadow=np.ones(t, bool),
        lights_diffuse=np.ones(t, bool), materials=[lc.export.materials.MaterialInfo()])


def heavy_geometry(lc, n_lights=100_000, n_side=700, pixels=19_200):
    """Lightcuts on a 980,000-triangle terrain: where ray tracing costs what it costs in
    production scenes, how does the whole render compare with Embree alone?"""
    sc = common.open_scene("many_lights")
    mesh = heightfield_mesh(lc, n_side)
    rng = np.random.default_rng(5)
    lx = synthetic_lights(lc, n_lights, rng)
    lx.position[:, 2] += 0.5  # above the terrain's bumps
    w = int(round(np.sqrt(pixels * 1.5)))
    h = int(round(pixels / w))
    cam = lc.export.camera.camera_rays(sc, sc.camera, w, h, (0, 0, w, h))
    t0 = time.perf_counter()
    r = lc.pipeline.Renderer(lc.pipeline.SceneArrays(mesh, lx), lc.settings.Settings(integrator="LIGHTCUTS"))
    setup = time.perf_counter() - t0
    with common.recorded_shadow_rays(lc, limit=10 ** 9) as batches:
        t0 = time.perf_counter()
        r.render(cam, w * h, 1)
        wall = time.perf_counter() - t0
    r.close()
    per_ray = common.embree_alone_seconds_per_ray(lc, batches)
    row = dict(triangles=len(mesh.triangles), point_lights=n_lights, pixels=w * h, setup_s=round(setup, 3),
               render_s=round(wall, 3), shadow_rays_per_pixel=round(r.stats.shadow_rays / (w * h), 2),
               embreex_alone_s=round(per_ray * r.stats.shadow_rays, 3),
               time_over_embreex_alone=round(wall / (per_ray * r.stats.shadow_rays), 3),
               core_s=round(r.stats.core_seconds, 3), trace_s=round(r.stats.trace_seconds, 3), batches=r.stats.batches)
    print(row, flush=True)
    return [row]


def write_csv(rows, path):
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


def plot(rows, scale_rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for name in dict.fromkeys(r["scene"] for r in rows):
        ref = next(r for r in rows if r["scene"] == name and r["integrator"] == "POINTS_REFERENCE")
        for mc, marker in zip(MAX_CUTS, "os^"):
            pts = [r for r in rows if r["scene"] == name and r["max_cut_size"] == mc]
            if not pts:
                continue
            axes[0].plot([p["render_s"] / ref["render_s"] for p in pts], [100 * p["p99_rel_error"] for p in pts],
                         marker=marker, label=f"{name}, max cut {mc}")
    axes[0].set_xscale("log")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("render time / reference render time")
    axes[0].set_ylabel("99th percentile relative error [%]")
    axes[0].set_title("Accuracy against time (error ratio 0.5%..10%)")
    axes[0].legend(fontsize=7)
    if scale_rows:
        n = [r["point_lights"] for r in scale_rows]
        axes[1].plot(n, [r["lightcuts_shadow_rays_per_pixel"] for r in scale_rows], "o-",
                     label="lightcuts: shadow rays / pixel")
        ref = [r for r in scale_rows if "reference_shadow_rays_per_pixel" in r]
        axes[1].plot([r["point_lights"] for r in ref], [r["reference_shadow_rays_per_pixel"] for r in ref], "s--",
                     label="reference: shadow rays / pixel")
        ax2 = axes[1].twinx()
        ax2.plot(n, [r["lightcuts_render_s"] for r in scale_rows], "x:", color="grey", label="lightcuts render s")
        ax2.set_ylabel("lightcuts render time [s]")
        axes[1].set_xscale("log")
        axes[1].set_yscale("log")
        axes[1].set_xlabel("point lights")
        axes[1].set_title("Light-count scaling (many_lights geometry)")
        axes[1].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path = common.RESULTS / "accuracy_vs_time.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--percent", type=int, default=50)
    ap.add_argument("--scaling-pixels", type=int, default=4800)
    ap.add_argument("--scaling-max", type=int, default=1_000_000)
    ap.add_argument("--reference-up-to", type=int, default=10_000)
    ap.add_argument("--quick", action="store_true", help="two ratios, one cut size, up to 100k lights")
    ap.add_argument("--heavy-only", action="store_true", help="only the 980k-triangle terrain run")
    ap.add_argument("scenes", nargs="*",
                    default=["cornell_box", "spot_and_sun", "many_lights", "hdri_objects", "sun_sky"])
    a = ap.parse_args()
    lc = common.addon()
    if a.heavy_only:
        common.RESULTS.mkdir(parents=True, exist_ok=True)
        write_csv(heavy_geometry(lc), common.RESULTS / "heavy_geometry.csv")
        return
    ratios, cuts = (RATIOS, MAX_CUTS) if not a.quick else ((0.02, 0.1), (1000,))
    common.RESULTS.mkdir(parents=True, exist_ok=True)
    rows = []
    for s in a.scenes:
        rows += sweep(lc, s, a.percent, ratios, cuts)
    write_csv(rows, common.RESULTS / "accuracy_vs_time.csv")
    counts = [c for c in (1_000, 10_000, 100_000, 1_000_000) if c <= (100_000 if a.quick else a.scaling_max)]
    scale_rows = scaling(lc, counts, a.scaling_pixels, a.reference_up_to)
    write_csv(scale_rows, common.RESULTS / "light_scaling.csv")
    write_csv(heavy_geometry(lc), common.RESULTS / "heavy_geometry.csv")
    plot(rows, scale_rows)


if __name__ == "__main__":
    main()
