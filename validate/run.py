"""The real-scene validation suite (`make validate`): scenes from public repositories, imported
with Blender's own importers, rendered with Cycles (direct light, converged, its own noise
measured), REFERENCE and LIGHTCUTS (one sample per pixel) and DEFAULT (the add-on's defaults); figures,
images and a report. Diagnosis of single figures: validate/probes.py.

    python validate/run.py [SCENE ...] [--out out/validate] [--readme README.md] [--no-cache]

Per scene (validate/scenes/<name>/: import_scene.py + SOURCE):
1. assets from the repository snapshots into $LC_CACHE/validate/<name>/src (fetch_assets.py),
2. the .blend, rebuilt when the import script, the shared kit or SOURCE change,
3. REFERENCE and LIGHTCUTS (one sample per pixel at its centre, the scene's other Lightcuts settings)
   and DEFAULT (the scene's settings as they are: the add-on's defaults, Stochastic lightcuts with
   128 samples and adaptive sampling), each in its own process,
4. Cycles at the scene's sample count N (seed 0) and at N/4 (seed 1), cached by scene and settings,
   twice: point-filtered (the truth of the 1-sample renders) and with a 1-pixel box (the truth of
   DEFAULT): var_N = mse(c_N/4, c_N) / 5 (noise ~ 1/spp; NOTES.md "Measuring against Cycles honestly"),
5. metrics against its truth's c_N: image mean ratio, relative RMSE (RMSE / mean of c_N) raw and with
   var_N subtracted, the fraction of pixels more than 2x off among the pixels where Cycles is converged
   enough to judge, render times; PNGs; out/validate/report.md, results.csv, results.json.
"""
import argparse
import csv
import hashlib
import importlib.metadata
import inspect
import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))
import fetch_assets  # noqa: E402
import sources  # noqa: E402

from lightcuts_addon.compare import cycles as compare_cycles  # noqa: E402
from lightcuts_addon.compare import images as pngs  # noqa: E402
from lightcuts_addon.compare import metrics, report
from lightcuts_addon.compare.run import _machine  # noqa: E402
from lightcuts_addon.exr import read_exr  # noqa: E402

PY = sys.executable
KIT = [HERE / "scene_kit.py", HERE / "formats.py", HERE / "mitsuba_import.py", ROOT / "tools" / "blender_env.py"]
NOISE_FRACTION = 4       # the noise render has N / 4 samples, another seed
MEAN_TARGET = 0.01       # |image mean ratio - 1|
RMSE_TARGET = 0.02       # relative RMSE, on top of Cycles' own relative noise
OFF_FACTOR = 2.0         # "more than 2x off"
JUDGE_NOISE = 0.2        # a pixel is judged when Cycles' noise there is below 20% of its value
DARK_FLOOR = 0.01        # of the image mean: values below count as this dark (no 0/0)
TIMEOUT = 3600
#: The engines judged and the pixel filter of the Cycles render each is judged against.
ENGINES = ("reference", "lightcuts", "default")
TRUTH = {"reference": "point", "lightcuts": "point", "default": "box"}


def log(msg):
    print(f"[validate {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def file_digest(paths, extra=""):
    h = hashlib.sha256()
    for p in paths:
        h.update(pathlib.Path(p).read_bytes())
    h.update(extra.encode())
    return h.hexdigest()


def bpy_version():
    return importlib.metadata.version("bpy")


# --------------------------------------------------------------------------------------------
# Scenes: assets, .blend
# --------------------------------------------------------------------------------------------

def build_blend(name, import_args=()):
    """The scene's .blend, built by its import script when missing or out of date (the key:
    the script, SOURCE, the shared kit, bpy's version and the script's arguments). With
    `import_args` (a variant, for diagnosis) it goes to the scene's variants/ folder."""
    folder = sources.SCENES / name
    import_args = list(import_args)
    key = file_digest([folder / "import_scene.py", folder / "SOURCE", *KIT], bpy_version() + repr(import_args))
    blend = sources.cache_root() / name / f"{name}.blend"
    if import_args:
        blend = sources.cache_root() / name / "variants" / f"{key[:16]}.blend"
    stamp = blend.with_suffix(".key")
    if blend.exists() and stamp.exists() and stamp.read_text().strip() == key:
        return blend, key
    src = fetch_assets.extract(sources.read_source(name))
    blend.parent.mkdir(parents=True, exist_ok=True)
    tmp = blend.with_name(blend.stem + ".tmp.blend")
    log(f"{name}: importing (validate/scenes/{name}/import_scene.py {' '.join(import_args)})")
    r = subprocess.run([PY, str(folder / "import_scene.py"), "--src", str(src), "--out", str(tmp), *import_args],
                       capture_output=True, text=True, timeout=TIMEOUT)
    if r.returncode != 0 or not tmp.exists():
        raise RuntimeError(f"import script failed ({r.returncode}):\n{_tail(r.stdout + r.stderr)}")
    print("\n".join(line for line in r.stdout.splitlines() if line.startswith("saved ")), flush=True)
    tmp.replace(blend)
    stamp.write_text(key + "\n")
    return blend, key


def _tail(text, n=25):
    return "\n".join(text.strip().splitlines()[-n:])


# --------------------------------------------------------------------------------------------
# Renders (one process each)
# --------------------------------------------------------------------------------------------

def render(blend, engine, exr, info_json, sets=(), **kw):
    """Run validate/render.py; (info dict, None) or (None, error text). `sets`: NAME=VALUE
    overrides of Lightcuts settings (variants only)."""
    args = [PY, str(HERE / "render.py"), str(blend), engine, str(exr), str(info_json)]
    for k, v in kw.items():
        args += [f"--{k}", str(v)]
    for item in sets:
        args += ["--set", item]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        return None, f"{engine}: no result after {TIMEOUT} s"
    if r.returncode != 0 or not pathlib.Path(info_json).exists():
        return None, f"{engine}: process ended with code {r.returncode}:\n{_tail(r.stdout + r.stderr)}"
    info = json.loads(pathlib.Path(info_json).read_text())
    info["subprocess_seconds"] = time.perf_counter() - t0
    return info, None


def cycles_key(blend_key, samples, seed, world, resolution, pixel_filter="point"):
    """Cycles renders are cached by the scene (its .blend's inputs), the render settings and
    the code that sets Cycles up."""
    settings = json.dumps(dict(samples=samples, seed=seed, world=world, resolution=resolution, filter=pixel_filter,
                               bpy=bpy_version(), configure=inspect.getsource(compare_cycles.configure_cycles)
                               + inspect.getsource(compare_cycles.set_light_paths)),
                          sort_keys=True)
    return hashlib.sha256((blend_key + settings).encode()).hexdigest()[:24]


def cycles_cached(name, blend, blend_key, samples, seed, world, resolution, use_cache=True, pixel_filter="point"):
    folder = sources.cache_root() / "cycles" / name
    folder.mkdir(parents=True, exist_ok=True)
    key = cycles_key(blend_key, samples, seed, world, resolution, pixel_filter)
    stem = f"{samples}spp_seed{seed}_{pixel_filter}_{key}"
    exr, info_json = folder / f"{stem}.exr", folder / f"{stem}.json"
    if use_cache and exr.exists() and info_json.exists():
        info = json.loads(info_json.read_text())
        info["cached"] = True
        return exr, info, None
    log(f"{name}: Cycles {samples} spp, seed {seed}, {pixel_filter} filter")
    info, err = render(blend, "cycles", exr, info_json, samples=samples, seed=seed, world=world, filter=pixel_filter)
    if info is not None:
        info["cached"] = False
    return exr, info, err


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------

def box_filter(img, radius=2):
    """Mean over a (2r+1)^2 window (edges: the part of the window inside the image)."""
    pad = np.pad(img, radius, mode="constant")
    ones = np.pad(np.ones_like(img), radius, mode="constant")
    k = 2 * radius + 1

    def window_sum(a):
        c = np.cumsum(np.cumsum(a, 0), 1)
        c = np.pad(c, ((1, 0), (1, 0)))
        return c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]

    return window_sum(pad) / window_sum(ones)


def cycles_noise(c_n, c_m, n, m):
    """(variance of c_N per pixel and channel averaged over the image, per-pixel standard
    deviation of c_N's channel mean): E[(c_M - c_N)^2] = var_M + var_N, var ~ 1/spp."""
    factor = n / m + 1.0
    var_n = metrics.reference_noise_variance(c_n, c_m, n, m)
    d = c_m.mean(-1) - c_n.mean(-1)
    sigma = np.sqrt(np.maximum(box_filter(d * d), 0.0) / factor)
    return var_n, sigma


def image_figures(img, c_n, var_n, sigma):
    """Figures of one image against the converged Cycles render."""
    mean_c = float(np.mean(c_n))
    mse = float(np.mean((img - c_n) ** 2))
    a, b = img.mean(-1), c_n.mean(-1)
    floor = DARK_FLOOR * float(b.mean())
    judged = sigma <= JUDGE_NOISE * np.maximum(b, floor)
    ratio = (a + floor) / (b + floor)
    off = judged & ((ratio > OFF_FACTOR) | (ratio < 1.0 / OFF_FACTOR))
    n_judged = int(judged.sum())
    return {
        "mean_ratio": float(np.mean(img)) / mean_c if mean_c > 0 else float("nan"),
        "rel_rmse": math.sqrt(mse) / mean_c if mean_c > 0 else float("nan"),
        "rel_rmse_corrected": metrics.relative_rmse_corrected(img, c_n, var_n),
        "judged_fraction": n_judged / judged.size,
        "off2x_fraction": (int(off.sum()) / n_judged) if n_judged else float("nan"),
        "brighter_2x_fraction": (int((judged & (ratio > OFF_FACTOR)).sum()) / n_judged) if n_judged else float("nan"),
    }


def targets_met(fig, noise_rel):
    return (abs(fig["mean_ratio"] - 1.0) <= MEAN_TARGET, fig["rel_rmse"] <= RMSE_TARGET + noise_rel)


# --------------------------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------------------------

def _labelled(rows, labels):
    """Images (h, w, 3 in [0, 1]) side by side with a white gap; a label over each when
    Pillow is there (it comes with matplotlib), none otherwise."""
    gap = np.ones((rows[0].shape[0], 4, 3))
    strip = np.concatenate(sum(([r, gap] for r in rows), [])[:-1], axis=1)
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return strip
    im = Image.fromarray(pngs.to_uint8(strip))
    head = Image.new("RGB", (im.width, 14), (255, 255, 255))
    draw = ImageDraw.Draw(head)
    x = 0
    for r, text in zip(rows, labels):
        draw.text((x + 2, 1), text, fill=(0, 0, 0))
        x += r.shape[1] + 4
    out = Image.new("RGB", (im.width, im.height + 14), (255, 255, 255))
    out.paste(head, (0, 0))
    out.paste(im, (0, 14))
    return np.asarray(out).astype(np.float64) / 255.0


def ratio_colours(img, ref, floor):
    """log2 of the per-pixel ratio of channel means, -1 (2x darker, blue) .. 0 (white) .. +1
    (2x brighter, red), clipped."""
    r = np.clip(np.log2((img.mean(-1) + floor) / (ref.mean(-1) + floor)), -1.0, 1.0)[..., None]
    white = np.ones(r.shape[:2] + (3,))
    red, blue = np.array([0.85, 0.1, 0.1]), np.array([0.1, 0.25, 0.85])
    return np.where(r > 0, white * (1 - r) + red * r, white * (1 + r) - blue * r)


def write_images(out, truths, images):
    """side_by_side.png (Cycles, REFERENCE, LIGHTCUTS, DEFAULT), difference_x4.png (|X - Cycles| x 4),
    ratio.png (log2 ratio to Cycles), each engine against the Cycles render of its own pixel filter
    (`truths`: filter -> image, `TRUTH`); one exposure for all, from the point truth's 95th percentile."""
    c_n = truths.get("point", next(iter(truths.values())))
    lum = c_n.mean(-1)
    p95 = float(np.percentile(lum, 95)) if lum.size else 0.0
    k = 0.7 / p95 if p95 > 0 else 1.0
    floor = DARK_FLOOR * float(lum.mean())
    names = [n for n in ENGINES if n in images and TRUTH[n] in truths]
    pngs.write_png(out / "side_by_side.png", _labelled(
        [pngs.srgb_encode(k * c_n)] + [pngs.srgb_encode(k * images[n]) for n in names],
        ["Cycles"] + [n.upper() for n in names]))
    pngs.write_png(out / "difference_x4.png", _labelled(
        [pngs.srgb_encode(4.0 * k * np.abs(images[n] - truths[TRUTH[n]])) for n in names],
        [f"|{n.upper()} - Cycles {TRUTH[n]}| x4" for n in names]))
    pngs.write_png(out / "ratio.png", _labelled(
        [ratio_colours(images[n], truths[TRUTH[n]], floor) for n in names],
        [f"{n.upper()} / Cycles: blue 1/2 .. red 2" for n in names]))
    return k


# --------------------------------------------------------------------------------------------
# One scene
# --------------------------------------------------------------------------------------------

def _truth(r, engine):
    """The Cycles figures (samples, noise, time) `engine` is judged against."""
    return r["cycles"] if TRUTH[engine] == "point" else r[f"cycles_{TRUTH[engine]}"]


def run_scene(name, out_root, use_cache=True):
    out = out_root / name
    out.mkdir(parents=True, exist_ok=True)
    res = {"scene": name, "errors": []}
    src = sources.read_source(name)
    res["source"] = {"repository": src.repository, "commit": src.commit, "licence": src.get("licence"),
                     "kind": src.get("kind")}
    try:
        blend, blend_key = build_blend(name)
    except (RuntimeError, subprocess.TimeoutExpired) as e:
        res["errors"].append(f"import: {e}")
        return res
    res["blend"] = str(blend)
    images, infos = {}, {}
    for engine in ENGINES:
        log(f"{name}: {engine.upper()}")
        info, err = render(blend, engine, out / f"{engine}.exr", out / f"{engine}.json")
        if err:
            res["errors"].append(err)
            continue
        infos[engine] = info
        images[engine] = read_exr(out / f"{engine}.exr")["Combined"][..., :3]
    first = next((infos[e] for e in ENGINES if e in infos), None)
    if first is None:
        return res
    props = first.get("scene", {})
    res.update(kind=props.get("validate_kind", ""), triangles=props.get("validate_triangles"),
               note=props.get("validate_note", ""), resolution=first["resolution"])
    world_kind = (first.get("world") or {}).get("kind")
    world = "keep" if world_kind in ("CONSTANT", "MAP") else "off"
    n = int(props.get("validate_cycles_samples", 1024))
    m = max(1, n // NOISE_FRACTION)
    truths, noise = {}, {}  # pixel filter -> Cycles' N-sample image; (var_N, per-pixel sigma)
    for pixel_filter in dict.fromkeys(TRUTH[e] for e in images):
        c, cinfo = {}, {}
        for samples, seed in ((n, 0), (m, 1)):
            exr, info, err = cycles_cached(name, blend, blend_key, samples, seed, world, first["resolution"],
                                           use_cache, pixel_filter)
            if err:
                res["errors"].append(err)
                return res
            shutil.copyfile(exr, out / f"cycles_{pixel_filter}_{samples}spp_seed{seed}.exr")
            c[seed] = read_exr(exr)["Combined"][..., :3]
            cinfo[seed] = info
        var_n, sigma = cycles_noise(c[0], c[1], n, m)
        mean_c = float(np.mean(c[0]))
        truths[pixel_filter], noise[pixel_filter] = c[0], (var_n, sigma)
        res["cycles" if pixel_filter == "point" else f"cycles_{pixel_filter}"] = {
            "samples": n, "noise_samples": m, "world": world, "mean": mean_c, "filter": pixel_filter,
            "noise_rel": math.sqrt(var_n) / mean_c if mean_c > 0 else float("nan"),
            "seconds": cinfo[0]["wall_seconds"], "cached": cinfo[0]["cached"],
            "noise_seconds": cinfo[1]["wall_seconds"], "noise_cached": cinfo[1]["cached"]}
    for engine, img in images.items():
        var_n, sigma = noise[TRUTH[engine]]
        fig = image_figures(img, truths[TRUTH[engine]], var_n, sigma)
        info = infos[engine]
        fig.update(seconds=info["wall_seconds"], render_seconds=info.get("render_seconds"),
                   point_lights=info.get("point_lights"), shadow_rays_per_pixel=info.get("shadow_rays_per_pixel"),
                   warnings=info.get("warnings", []), simulated=info.get("simulated", {}))
        fig["mean_ok"], fig["rmse_ok"] = targets_met(fig, _truth(res, engine)["noise_rel"])
        res[engine] = fig
    if "reference" in images and "lightcuts" in images:
        ref = images["reference"]
        mr = float(np.mean(ref))
        res["lightcuts"]["vs_reference_rel_rmse"] = metrics.rmse(images["lightcuts"], ref) / mr if mr > 0 else None
        res["lightcuts"]["vs_reference_mean_ratio"] = float(np.mean(images["lightcuts"])) / mr if mr > 0 else None
    res["exposure"] = write_images(out, truths, images)
    (out / "result.json").write_text(json.dumps(res, indent=2, default=str))
    return res


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------

def _pct(x, signed=False):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{100 * x:+.1f}%" if signed else f"{100 * x:.1f}%"


def _ratio(x):
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f}"


def _mark(ok):
    return "" if ok else " **x**"


HEADER = ["scene", "what it tests", "tris", "pixels", "Cycles spp (noise point / box)", "REF mean ratio",
          "REF rel. RMSE (corr.)", "REF >2x off", "LC mean ratio", "LC rel. RMSE (corr.)", "LC >2x off",
          "LC vs REF rel. RMSE", "DEF mean ratio", "DEF rel. RMSE (corr.)", "DEF >2x off",
          "time Cy / REF / LC / DEF", "targets REF / DEF"]


def table_row(r):
    if "cycles" not in r or "reference" not in r:
        return [r["scene"], r.get("kind", "")] + [""] * (len(HEADER) - 3) + [
            "failed: " + "; ".join(e.splitlines()[0] for e in r["errors"])]
    cy, ref = r["cycles"], r["reference"]
    lc, de, cy_box = r.get("lightcuts", {}), r.get("default", {}), r.get("cycles_box", {})

    def met(f):
        return "-" if not f else ("met" if f["mean_ok"] and f["rmse_ok"] else "**not met**")

    def secs(f):
        return f"{f['seconds']:.1f}" if f else "-"

    def rmse(f):
        return f"{_pct(f.get('rel_rmse'))} ({_pct(f.get('rel_rmse_corrected'))})" if f else "-"
    return [r["scene"], r.get("kind", ""), f"{r['triangles']:,}" if r.get("triangles") else "-",
            f"{r['resolution'][0]}x{r['resolution'][1]}",
            f"{cy['samples']} ({_pct(cy['noise_rel'])} / {_pct(cy_box.get('noise_rel'))})",
            _ratio(ref["mean_ratio"]) + _mark(ref["mean_ok"]), rmse(ref) + _mark(ref["rmse_ok"]),
            _pct(ref["off2x_fraction"]), _ratio(lc.get("mean_ratio")), rmse(lc), _pct(lc.get("off2x_fraction")),
            _pct(lc.get("vs_reference_rel_rmse")),
            _ratio(de.get("mean_ratio")) + (_mark(de["mean_ok"]) if de else ""),
            rmse(de) + (_mark(de["rmse_ok"]) if de else ""), _pct(de.get("off2x_fraction")),
            f"{cy['seconds']:.0f}{' (cached)' if cy['cached'] else ''} / {ref['seconds']:.1f} / {secs(lc)} / "
            f"{secs(de)}",
            f"{met(ref)} / {met(de)}"]


def markdown_table(results):
    return report.markdown_table(HEADER, [table_row(r) for r in results])


def not_simulated(r):
    """What the engine reported it does not simulate as Cycles does (its warnings)."""
    seen = []
    for engine in ENGINES:
        for w in r.get(engine, {}).get("warnings", []):
            if w not in seen:
                seen.append(w)
    return seen


def write_report(results, out_root, meta):
    L = ["# Real-scene validation: Lightcuts against Cycles", "",
         f"{meta['date']}; {meta['machine']}; Blender {meta['blender']}; command `{meta['command']}`; "
         f"the suite took {meta['seconds'] / 60:.1f} min ({meta['cycles_cached']} of {meta['cycles_total']} "
         f"Cycles renders from the cache; 5-minute load average {meta['load'][0]:.1f} at the start, "
         f"{meta['load'][1]:.1f} at the end, on {os.cpu_count()} cores).", "",
         "Cycles: direct light only, the settings of `lightcuts_addon/compare/cycles.py` (`configure_cycles`: all "
         "bounces 0, no denoising, adaptive sampling, guiding or clamping, light tree on), "
         f"seed 0 at N samples; its noise from a second render at N/{NOISE_FRACTION} samples with seed 1: "
         f"var_N = mse(c_N/{NOISE_FRACTION}, c_N) / {NOISE_FRACTION + 1} (noise = sqrt(var_N) / mean). "
         "REFERENCE (POINTS_REFERENCE: every point light, one shadow ray each) and LIGHTCUTS (2005): one sample "
         "per pixel at its centre, the scene's other settings, against point-filtered Cycles (a Gaussian "
         "filter 0.01 pixel wide); DEFAULT: the add-on's "
         "defaults as the scene has them (Stochastic lightcuts, 128 samples, adaptive sampling), against Cycles "
         "with a 1-pixel box filter (a second pair of renders). *rel. RMSE*: RMSE over Cycles' image mean, raw "
         "and (in brackets) with var_N subtracted. *>2x off*: pixels whose channel mean differs from Cycles' by "
         f"more than {OFF_FACTOR:g}x (values below {DARK_FLOOR:g} x the image mean count as that floor), among the "
         f"pixels where Cycles' own noise (5x5 window) is below {100 * JUDGE_NOISE:.0f}% of its value. "
         f"Targets (REFERENCE, DEFAULT): mean ratio within {100 * MEAN_TARGET:g}% and raw relative RMSE within "
         f"{100 * RMSE_TARGET:g}% plus Cycles' noise; **x** marks a miss. Times: wall seconds of the render "
         "(scene export and EXR writing included).", "",
         markdown_table(results), ""]
    for r in results:
        L += [f"## {r['scene']}", "",
              f"{r.get('kind', '')}. Source: github.com/{r['source']['repository']} at {r['source']['commit'][:10]} "
              f"({r['source']['licence']}); provenance and changes in `validate/scenes/{r['scene']}/SOURCE`."
              + (f" {r['note']}" if r.get("note") else ""), ""]
        for e in r["errors"]:
            L += ["```", e, "```", ""]
        if "cycles" in r:
            L += ["Cycles | REFERENCE | LIGHTCUTS | DEFAULT (one exposure: Cycles' 95th percentile at 0.7, plain sRGB; "
                  "each difference against the Cycles render of its own pixel filter):", "",
                  f"![{r['scene']}]({r['scene']}/side_by_side.png)", "",
                  f"![difference x4]({r['scene']}/difference_x4.png)", "",
                  f"![ratio]({r['scene']}/ratio.png)", ""]
        ns = not_simulated(r)
        L += ["Not simulated as Cycles does (the engine's warnings): " + ("; ".join(ns) if ns else "nothing") + ".", ""]
        sim = r.get("reference", {}).get("simulated") or {}
        if sim:
            L += ["Simulated (REFERENCE): " + "; ".join(f"{k}: {v}" for k, v in sim.items()) + ".", ""]
        lsim = r.get("lightcuts", {}).get("simulated") or {}
        if lsim.get("light trees"):
            L += [f"LIGHTCUTS: light trees {lsim['light trees']}; {r['lightcuts'].get('shadow_rays_per_pixel', 0):.1f} "
                  f"shadow rays per pixel (REFERENCE: "
                  f"{r.get('reference', {}).get('shadow_rays_per_pixel', 0):.1f}).", ""]
        if "default" in r:
            L += [f"DEFAULT: {r['default'].get('shadow_rays_per_pixel', 0):.1f} shadow rays per pixel in "
                  f"{r['default']['seconds']:.1f} s.", ""]
    (out_root / "report.md").write_text("\n".join(L))


CSV_FIELDS = ["scene", "kind", "triangles", "width", "height", "cycles_samples", "cycles_noise_rel", "cycles_seconds",
              "engine", "cycles_filter", "mean_ratio", "rel_rmse", "rel_rmse_corrected", "off2x_fraction",
              "brighter_2x_fraction",
              "judged_fraction", "seconds", "point_lights", "shadow_rays_per_pixel", "mean_ok", "rmse_ok",
              "vs_reference_rel_rmse", "errors"]


def write_csv(results, path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, CSV_FIELDS)
        w.writeheader()
        for r in results:
            width, height = r.get("resolution") or (None, None)
            base = {"scene": r["scene"], "kind": r.get("kind"), "triangles": r.get("triangles"),
                    "width": width, "height": height,
                    "errors": " | ".join(e.splitlines()[0] for e in r["errors"])}
            engines = [e for e in ENGINES if e in r] or [None]
            for e in engines:
                row = dict(base, engine=e)
                if e:
                    truth = _truth(r, e) if ("cycles" if TRUTH[e] == "point" else f"cycles_{TRUTH[e]}") in r else {}
                    row.update(cycles_samples=truth.get("samples"), cycles_noise_rel=truth.get("noise_rel"),
                               cycles_seconds=truth.get("seconds"), cycles_filter=TRUTH[e])
                    row.update({k: r[e].get(k) for k in CSV_FIELDS if k in r[e]})
                w.writerow(row)


def update_readme(readme, results, meta):
    a, b = "<!-- validate:begin -->", "<!-- validate:end -->"
    p = pathlib.Path(readme)
    text = p.read_text()
    if a not in text or b not in text:
        log(f"{readme} has no {a} ... {b} markers: not updated")
        return
    body = (f"Measured {meta['date']} on {meta['machine']}, Blender {meta['blender']}, `{meta['command']}` "
            f"({meta['seconds'] / 60:.0f} min).\n\n" + markdown_table(results) + "\n")
    head, rest = text.split(a, 1)
    p.write_text(head + a + "\n" + body + b + rest.split(b, 1)[1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="*", help="scene names (default: all under validate/scenes)")
    ap.add_argument("--out", default=str(ROOT / "out" / "validate"))
    ap.add_argument("--readme", help="replace the table between the validate markers of this file")
    ap.add_argument("--no-cache", action="store_true", help="render Cycles again even when cached")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()[1]
    names = a.scenes or sources.scene_names()
    out_root = pathlib.Path(a.out)
    out_root.mkdir(parents=True, exist_ok=True)
    try:  # every scene's assets first: a missing snapshot stops the suite before anything renders
        for name in names:
            fetch_assets.extract(sources.read_source(name), verbose=False)
    except fetch_assets.MissingAsset as e:
        print(f"validate: {e}", file=sys.stderr)
        return 2
    results = []
    for name in names:
        results.append(run_scene(name, out_root, use_cache=not a.no_cache))
        print(report.markdown_table(HEADER, [table_row(results[-1])]), flush=True)
    cy = [r[k] for r in results for k in ("cycles", "cycles_box") if k in r]
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": _machine(), "blender": bpy_version(),
            "command": ("make validate" if os.environ.get("MAKELEVEL")
                        else " ".join(["python validate/run.py", *sys.argv[1:]])),
            "seconds": time.perf_counter() - t0,
            "load": (load0, os.getloadavg()[1]),  # 5-minute load averages at start and end (a shared machine)
            "cycles_cached": sum(int(c["cached"]) + int(c["noise_cached"]) for c in cy),
            "cycles_total": 2 * len(cy)}
    write_report(results, out_root, meta)
    write_csv(results, out_root / "results.csv")
    (out_root / "results.json").write_text(json.dumps({"meta": meta, "results": results}, indent=2, default=str))
    if a.readme:
        update_readme(a.readme, results, meta)
    log(f"done in {meta['seconds'] / 60:.1f} min: {out_root / 'report.md'}")
    return 1 if any(r["errors"] for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
