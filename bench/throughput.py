"""Throughput of the pipeline on each sample scene (a benchmark, not a test).

For each scene: export time, render time, shadow rays per second of the whole render,
and the raw embreex throughput on the same rays (recorded from the render, re-traced
alone on the same threads), so the overhead of everything that is not ray tracing shows.

usage: .venv/bin/python bench/throughput.py [--integrator REFERENCE|LIGHTCUTS] [--percent N] [scenes...]
Writes bench/results/throughput_<integrator>.csv.
"""
import argparse
import csv

import common


def run_scene(lc, name, integrator, percent):
    sc = common.open_scene(name, percent)
    with common.recorded_shadow_rays(lc) as batches:
        _, st, wall = common.render(sc, lc, integrator=integrator)
    per_ray = common.embree_alone_seconds_per_ray(lc, batches)
    rays = st["shadow_rays"]
    return {
        "scene": name,
        "integrator": integrator,
        "pixels": st["region"][2] * st["region"][3],
        "point_lights": st["point_lights"],
        "triangles": st["triangles"],
        "export_s": round(st["export_seconds"], 4),
        "render_s": round(wall, 3),
        "shadow_rays": rays,
        "shadow_rays_per_pixel": round(st["shadow_rays_per_pixel"], 2),
        "render_Mrays_per_s": round(rays / wall / 1e6, 3),
        "embreex_alone_Mrays_per_s": round(1e-6 / per_ray, 3),
        "time_over_embreex_alone": round((wall / rays) / per_ray, 3) if rays else float("nan"),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--integrator", default="POINTS_REFERENCE")
    ap.add_argument("--percent", type=int, default=100)
    ap.add_argument("scenes", nargs="*",
                    default=["cornell_box", "spot_and_sun", "many_lights", "hdri_objects", "sun_sky"])
    a = ap.parse_args()
    lc = common.addon()
    rows = [run_scene(lc, s, a.integrator, a.percent) for s in a.scenes]
    common.RESULTS.mkdir(parents=True, exist_ok=True)
    path = common.RESULTS / f"throughput_{a.integrator.lower()}.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    keys = list(rows[0])
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(str(r[k]) for k in keys))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
