"""Throughput of the foundation pipeline on each sample scene (a benchmark, not a test).

For each scene: export time, render time, shadow rays per second of the whole render,
and the raw embreex throughput on the same rays (recorded from the render, re-traced
alone on the same threads), so the overhead of everything that is not ray tracing shows.

usage: .venv/bin/python bench/throughput.py [--integrator REFERENCE|LIGHTCUTS] [--percent N] [scenes...]
Writes bench/results/throughput.csv.
"""
import argparse
import csv
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import blender_env  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402

RECORD_LIMIT = 8_000_000  # rays kept for the raw-embreex replay


def run_scene(addon, blend, integrator, percent):
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    sc = bpy.context.scene
    sc.render.engine = 'LIGHTCUTS'
    sc.lightcuts.integrator = integrator
    sc.render.resolution_percentage = percent
    Tracer = addon.tracer.Tracer
    original = Tracer.occluded
    recorded = []
    count = [0]

    def recording(self, o, d, t):
        if count[0] < RECORD_LIMIT:
            recorded.append((self, o.copy(), d.copy(), t.copy()))
            count[0] += len(t)
        return original(self, o, d, t)

    Tracer.occluded = recording
    try:
        t0 = time.perf_counter()
        bpy.ops.render.render()
        wall = time.perf_counter() - t0
    finally:
        Tracer.occluded = original
    st = dict(addon.engine.LAST_STATS)
    # Raw embreex on the recorded rays: same scene object, same thread split, nothing else.
    n = sum(len(r[3]) for r in recorded)
    pool = addon.tracer.thread_pool()
    for tracer, *_ in recorded:
        tracer._pool = pool  # the render's pool is shut down; same thread count
    t0 = time.perf_counter()
    for tracer, o, d, t in recorded:
        original(tracer, o, d, t)
    raw = time.perf_counter() - t0
    pool.shutdown()
    return {
        "scene": blend.stem,
        "integrator": integrator,
        "pixels": st["region"][2] * st["region"][3],
        "point_lights": st["point_lights"],
        "triangles": st["triangles"],
        "export_s": round(st["export_seconds"], 4),
        "render_s": round(wall, 3),
        "shadow_rays": st["shadow_rays"],
        "shadow_rays_per_pixel": round(st["shadow_rays_per_pixel"], 2),
        "render_Mrays_per_s": round(st["shadow_rays"] / wall / 1e6, 3),
        "embreex_raw_Mrays_per_s": round(n / raw / 1e6, 3) if raw > 0 else float("nan"),
        "time_over_raw_embreex": round((wall / st["shadow_rays"]) / (raw / n), 3) if n and st["shadow_rays"] else float("nan"),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--integrator", default="REFERENCE")
    ap.add_argument("--percent", type=int, default=100)
    ap.add_argument("scenes", nargs="*", default=["cornell_box", "spot_and_sun", "many_lights"])
    a = ap.parse_args()
    addon = blender_env.install_extension()
    rows = [run_scene(addon, ROOT / "sample_blends" / f"{s}.blend", a.integrator, a.percent) for s in a.scenes]
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"throughput_{a.integrator.lower()}.csv"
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
