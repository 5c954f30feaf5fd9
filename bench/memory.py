"""Peak memory of renders against samples per pixel (a benchmark, not a test).

Each render runs in a process of its own (peak resident memory is per process): the sample
scenes at 1, 16 and 256 samples per pixel, and the Cornell box at 1024. Tiles shrink at high
sample counts (engine.MAX_SAMPLES_PER_TILE eye samples at once), so the peak should stay
near bpy's own footprint plus the scene, whatever the sample count.

usage: .venv/bin/python bench/memory.py [--percent N] [scenes...]
Writes bench/results/memory.csv and prints a markdown table.
"""
import argparse
import csv
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"

CHILD = r'''
import json, resource, sys, time
sys.path.insert(0, sys.argv[1] + "/bench")
import common
lc = common.addon()
if sys.argv[5] == "1":
    lc.engine.MAX_SAMPLES_PER_TILE = 1 << 40  # the old behaviour: a tile holds all its samples
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
sc = common.open_scene(sys.argv[2], int(sys.argv[3]))
_, st, wall = common.render(sc, lc, samples=int(sys.argv[4]))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print("RESULT " + json.dumps({"wall": wall, "peak_kib": peak, "before_kib": base, "tiles": st["tiles"],
                              "region": st["region"]}))
'''


def measure(scene, percent, spp, unbounded=False):
    r = subprocess.run([sys.executable, "-c", CHILD, str(ROOT), scene, str(percent), str(spp), str(int(unbounded))],
                       capture_output=True, text=True, timeout=3600)
    line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"{scene} {spp} spp failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    return json.loads(line[7:])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--percent", type=int, default=25)
    ap.add_argument("--unbounded", action="store_true",
                    help="tiles of the full Tile Size whatever the sample count (the behaviour before the bound)")
    ap.add_argument("scenes", nargs="*", default=["cornell_box", "spot_and_sun", "many_lights", "hdri_objects",
                                                  "sun_sky"])
    a = ap.parse_args()
    runs = [(s, spp) for s in a.scenes for spp in (1, 16, 256)]
    if "cornell_box" in a.scenes:
        runs.append(("cornell_box", 1024))
    rows = []
    for scene, spp in runs:
        m = measure(scene, a.percent, spp, a.unbounded)
        w, h = m["region"][2:]
        row = {"scene": scene, "bounded": not a.unbounded, "percent": a.percent, "pixels": w * h, "spp": spp,
               "eye_samples": w * h * spp,
               "tiles": m["tiles"], "wall_s": round(m["wall"], 2), "bpy_and_scene_mib": round(m["before_kib"] / 1024),
               "peak_mib": round(m["peak_kib"] / 1024)}
        rows.append(row)
        print(row, flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / ("memory_unbounded.csv" if a.unbounded else "memory.csv"), "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    print("| scene | spp | eye samples | tiles | peak MiB (before render) | time s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['spp']} | {r['eye_samples']:,} | {r['tiles']} | {r['peak_mib']} "
              f"({r['bpy_and_scene_mib']}) | {r['wall_s']} |")


if __name__ == "__main__":
    main()
