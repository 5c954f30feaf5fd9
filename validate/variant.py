"""A variant of one validation scene, for diagnosis: the scene built with other import-script
options and/or rendered with other Lightcuts settings, against Cycles on the same variant.

    python validate/variant.py SCENE [--import-args "--offset 0.01"] [--set NAME=VALUE ...]
                               [--engine reference|lightcuts|default] [--samples N] [--label TEXT]

Cycles renders are cached like the suite's (a variant with the scene's own import arguments
reuses the suite's); figures as in the report; images in out/validate/variants/<label>/.
"""
import argparse
import json
import pathlib
import shlex
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import run  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--import-args", default="", help="options for the scene's import_scene.py")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="Lightcuts setting")
    # default: the add-on's defaults (Stochastic, adaptive) with the --set overrides, against box-filtered Cycles.
    ap.add_argument("--engine", default="reference", choices=["reference", "lightcuts", "default"])
    ap.add_argument("--samples", type=int, help="Cycles samples (default: the scene's)")
    ap.add_argument("--label", help="output folder name (default: from the options)")
    a = ap.parse_args(argv)
    import_args = shlex.split(a.import_args)
    label = a.label or "_".join([a.scene, a.engine, *[x.strip("-") for x in import_args], *a.set]) \
        .replace("=", "-").replace("/", "-")
    out = run.ROOT / "out" / "validate" / "variants" / label
    out.mkdir(parents=True, exist_ok=True)
    blend, key = run.build_blend(a.scene, import_args)
    info, err = run.render(blend, a.engine, out / f"{a.engine}.exr", out / f"{a.engine}.json", sets=a.set)
    if err:
        print(err, file=sys.stderr)
        return 1
    img = run.read_exr(out / f"{a.engine}.exr")["Combined"][..., :3]
    world = "keep" if (info.get("world") or {}).get("kind") in ("CONSTANT", "MAP") else "off"
    n = a.samples or int(info.get("scene", {}).get("validate_cycles_samples", 1024))
    m = max(1, n // run.NOISE_FRACTION)
    name = a.scene if not import_args else f"{a.scene}-{key[:16]}"
    c = {}
    for samples, seed in ((n, 0), (m, 1)):
        exr, cinfo, err = run.cycles_cached(name, blend, key, samples, seed, world, info["resolution"],
                                            pixel_filter=run.TRUTH[a.engine])
        if err:
            print(err, file=sys.stderr)
            return 1
        c[seed] = run.read_exr(exr)["Combined"][..., :3]
    var_n, sigma = run.cycles_noise(c[0], c[1], n, m)
    fig = run.image_figures(img, c[0], var_n, sigma)
    fig.update(cycles_samples=n, cycles_noise_rel=float(np.sqrt(var_n) / np.mean(c[0])),
               seconds=info["wall_seconds"], point_lights=info.get("point_lights"),
               simulated=info.get("simulated"), warnings=info.get("warnings"))
    run.write_images(out, {run.TRUTH[a.engine]: c[0]}, {a.engine: img})
    (out / "figures.json").write_text(json.dumps(fig, indent=2, default=str))
    print(f"{label}: mean ratio {fig['mean_ratio']:.4f}, rel. RMSE {100 * fig['rel_rmse']:.2f}% "
          f"(corrected {100 * fig['rel_rmse_corrected']:.2f}%, Cycles {n} spp noise "
          f"{100 * fig['cycles_noise_rel']:.2f}%), >2x off {100 * fig['off2x_fraction']:.2f}% of "
          f"{100 * fig['judged_fraction']:.0f}% judged, {fig['point_lights']} point lights, "
          f"{fig['seconds']:.1f} s; {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
