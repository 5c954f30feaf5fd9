"""What the default bounce count costs: each sample scene with its Light Paths at Cycles'
defaults (Max Bounces 12, Diffuse 4: Lightcuts takes min = 4 bounces from them), against the
same scene with direct light only (Max Bounces 0, as the committed scenes ask), and against
Cycles with the same bounces (compare.cycles.configure_cycles, seed 0).

usage: .venv/bin/python bench/default_bounces.py [--percent 50] [--cycles-samples 256] [SCENE ...]
Prints a Markdown table and writes bench/results/default_bounces.csv."""
import argparse
import csv
import importlib
import pathlib
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402

SCENES = ["cornell_box", "spot_and_sun", "many_lights", "hdri_objects", "sun_sky"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="*", default=SCENES)
    ap.add_argument("--percent", type=int, default=50)
    ap.add_argument("--cycles-samples", type=int, default=256)
    a = ap.parse_args()
    lc = common.addon()
    cyc = importlib.import_module(lc.__name__ + ".compare.cycles")
    rows = []
    for name in a.scenes:
        sc = common.open_scene(name, a.percent)
        # Warm-up (world bake, kernels), then direct light only as the scene asks.
        common.render(sc, lc)
        direct, st0, t0 = common.render(sc, lc)
        sc.cycles.max_bounces, sc.cycles.diffuse_bounces = 12, 4  # Cycles' defaults
        sc.render.engine = 'LIGHTCUTS'
        full, st1, t1 = common.render(sc, lc)
        b = int(st1["indirect_bounces"])
        ref, _ = cyc.render_cycles(sc, a.cycles_samples, 0, pathlib.Path(tempfile.mkdtemp(prefix="lc-bench-")) /
                                   "c.exr", world=sc.world if st1["world"]["kind"] != "BLACK" else None, bounces=b)
        m0, m1, mc = float(direct.mean()), float(full.mean()), float(ref.mean())
        rows.append(dict(scene=name, pixels=f"{direct.shape[1]}x{direct.shape[0]}", bounces=b,
                         vpls=st1.get("vpls"), direct_s=round(t0, 2), default_s=round(t1, 2),
                         time_ratio=round(t1 / t0, 2), direct_mean=m0, default_mean=m1,
                         mean_change=round(m1 / m0 - 1.0, 4), cycles_mean=mc, mean_error=round(m1 / mc - 1.0, 4),
                         rays_direct=round(st0["shadow_rays_per_pixel"], 1),
                         rays_default=round(st1["shadow_rays_per_pixel"], 1)))
        print(rows[-1], flush=True)
    out = common.RESULTS / "default_bounces.csv"
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("| scene | pixels | bounces | VPLs | direct s | default s | time x | shadow rays/px | image mean change "
          "| mean vs Cycles (same bounces) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['pixels']} | {r['bounces']} | {r['vpls']} | {r['direct_s']} | {r['default_s']} | "
              f"{r['time_ratio']} | {r['rays_direct']} -> {r['rays_default']} | {100 * r['mean_change']:+.1f}% | "
              f"{100 * r['mean_error']:+.1f}% |")
    print(f"wrote {out}")
    common.blender_env.shutdown()


if __name__ == "__main__":
    main()
