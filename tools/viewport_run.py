"""`make test-viewport`: Rendered shading, Material Preview and thumbnails in a real Blender with a
real window, checked against final renders (issue 16).

Debian trixie's `blender` (tools/blender_cli.sh, the chroot of `make blender-cli`) runs under Xvfb
with Mesa's software OpenGL (llvmpipe); tools/viewport_ui.py drives it from a timer. This script
installs the extension into a private user directory, generates the sample scenes for that Blender
(4.x cannot open files saved by 5.x; cached under LC_CACHE by the generator's hash), runs the
window, then reads the X framebuffer dumps and writes out/viewport/: PNG screenshots, the crops of
the viewport region next to the final renders, report.md and report.json.

Checks (the run fails when one does not hold):
- each refined viewport image against the F12 render of the same view and state (a camera built
  from the region's view and window matrices; both through the scene's view transform): Pearson
  correlation of luminance >= CORRELATION_MIN, mean absolute difference <= MEAN_ABS_MAX levels;
- a moved light is visible: the two viewport images differ (mean absolute difference >=
  MOVE_MIN levels where the light moved) and each matches its own state's render better than the
  other state's;
- Material Preview (EEVEE) draws an image (not blank);
- thumbnails of a material, a light and a world are rendered by Lightcuts as previews, not black.

usage: python tools/viewport_run.py [--out out/viewport] [--only SCENE ...] [--size 640x400]
"""
import argparse
import hashlib
import json
import os
import pathlib
import shutil
import struct
import subprocess
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
CLI = ROOT / "tools" / "blender_cli.sh"
MAKE_SCENES = ROOT / "sample_blends" / "make_scenes.py"
UI = ROOT / "tools" / "viewport_ui.py"

CORRELATION_MIN = 0.99
MEAN_ABS_MAX = 3.0  # 8-bit levels
MOVE_MIN = 2.0  # 8-bit levels, over the pixels that changed by more than 8 levels

#: Scenes: which light moves (by how much), and what else runs there.
SCENES = [
    dict(name="cornell_box", light="AreaLight", move=[0.45, 0.25, -0.3], material_preview=True),
    dict(name="spot_and_sun", light="Bulb", move=[1.6, 0.8, -0.6]),
    # Viewport > Pixel Size 2: the final level at 320x240 (the render too), 4x less work on 10,000 lights.
    dict(name="many_lights", light="P03440", move=[0.0, 1.5, 1.0], pixel_size=2, timeout=1500),
    dict(name="hdri_objects", timeout=1200),
    dict(name="sun_sky", light="Sun", rotate=[0.25, 0.0, 0.6], timeout=1200),
]
THUMBNAILS = [dict(scene="hdri_objects", ids=[["materials", "Floor"], ["worlds", None]]),
              dict(scene="cornell_box", ids=[["lights", "AreaLight"], ["materials", "White"]])]


def read_xwd(path):
    """An X window dump (`xwd -root` of a TrueColor screen, 24 or 32 bits per pixel) as (h, w, 3) uint8."""
    b = pathlib.Path(path).read_bytes()
    h = struct.unpack('>25I', b[:100])
    header, w, height, byte_order, bpp, bpl, ncolors = h[0], h[4], h[5], h[7], h[11], h[12], h[19]
    red, green, blue = h[14], h[15], h[16]
    if bpp not in (24, 32):
        raise ValueError(f"{path}: {bpp} bits per pixel (expected a 24-bit TrueColor screen)")
    nb = bpp // 8
    off = header + ncolors * 12
    raw = np.frombuffer(b[off:off + bpl * height], np.uint8).reshape(height, bpl)[:, :w * nb].reshape(height, w, nb)
    order = range(nb) if byte_order == 0 else range(nb - 1, -1, -1)  # LSBFirst: byte k holds bits 8k..8k+7
    px = sum(raw[..., i].astype(np.uint32) << (8 * k) for k, i in enumerate(order))

    def chan(mask):
        shift = (mask & -mask).bit_length() - 1
        return ((px & mask) >> shift).astype(np.uint8)
    return np.stack([chan(red), chan(green), chan(blue)], -1)


def crop_region(shot, geo):
    """The viewport region of a root-window screenshot (window and region coordinates from Blender,
    y up from the window's bottom)."""
    wx, wy, ww, wh = geo["window"]
    rx, ry, rw, rh = geo["region"]
    top = shot.shape[0] - (wy + wh) if wy + wh <= shot.shape[0] else 0
    y0 = top + wh - (ry + rh)
    return shot[y0:y0 + rh, wx + rx:wx + rx + rw]


def luminance(img):
    return img[..., :3].astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def compare(a, b):
    la, lb = luminance(a), luminance(b)
    corr = float(np.corrcoef(la.ravel(), lb.ravel())[0, 1]) if la.std() > 0 and lb.std() > 0 else float("nan")
    return {"correlation": corr, "mean_abs": float(np.abs(a[..., :3].astype(float) - b[..., :3]).mean())}


def run(cmd, log, env=None, timeout=3600):
    t0 = time.perf_counter()
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env, timeout=timeout)
    with open(log, "a") as f:
        f.write(f"$ {' '.join(map(str, cmd))}\n{p.stdout}\n{p.stderr}\n[exit {p.returncode}, "
                f"{time.perf_counter() - t0:.1f} s]\n")
    if p.returncode != 0:
        raise RuntimeError(f"{cmd[1] if len(cmd) > 1 else cmd[0]} failed (exit {p.returncode}), see {log}:\n"
                           f"{p.stderr[-2000:]}")
    return p.stdout


def scenes(cache, env, log, names):
    """The sample scenes generated by the chroot's Blender (cached by make_scenes.py's hash)."""
    key = hashlib.sha256(MAKE_SCENES.read_bytes() + (ROOT / "lightcuts_addon" / "compat.py").read_bytes())
    d = cache / "viewport" / f"scenes-{key.hexdigest()[:12]}"
    missing = [n for n in names if not (d / f"{n}.blend").exists()]
    if missing:
        d.mkdir(parents=True, exist_ok=True)
        run([CLI, "run", "-b", "--python", MAKE_SCENES, "--", *missing, "--out", d], log, env=env)
    return d


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "viewport")
    ap.add_argument("--cache", type=pathlib.Path,
                    default=pathlib.Path(os.environ.get("LC_CACHE", "/var/cache/lightcuts")))
    ap.add_argument("--only", action="append")
    ap.add_argument("--size", default="640x480", help="Blender's window, WxH")
    ap.add_argument("--no-thumbnails", action="store_true")
    a = ap.parse_args(argv)
    t_all = time.perf_counter()
    out = a.out.resolve()
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    log = out / "log.txt"
    cache = a.cache.resolve()
    zip_path = sorted((ROOT / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)[-1].resolve()
    zip_path = pathlib.Path(shutil.copy2(zip_path, out / zip_path.name))
    user = cache / "viewport" / "user"
    shutil.rmtree(user, ignore_errors=True)
    user.mkdir(parents=True)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user), LC_CACHE=str(cache))
    run([CLI, "setup-x"], log, env=env)
    version = run([CLI, "run", "--version"], log, env=env).splitlines()[0]
    run([CLI, "run", "--command", "extension", "install-file", "-r", "user_default", "-e", zip_path], log, env=env)
    items = [s for s in SCENES if not a.only or s["name"] in a.only]
    names = sorted({s["name"] for s in items} | ({t["scene"] for t in THUMBNAILS} if not a.no_thumbnails else set()))
    sdir = scenes(cache, env, log, names)
    spec = dict(out=str(out), scenes=[dict(s, blend=str(sdir / f"{s['name']}.blend")) for s in items],
                thumbnails=[] if a.no_thumbnails else [dict(t, blend=str(sdir / f"{t['scene']}.blend"))
                                                       for t in THUMBNAILS])
    (out / "spec.json").write_text(json.dumps(spec, indent=1))
    w, h = (int(x) for x in a.size.split("x"))
    t_ui = time.perf_counter()
    run([CLI, "xrun", f"{w + 160}x{h + 120}", "-p", "0", "0", w, h, spec["scenes"][0]["blend"], "--python", UI, "--",
         out / "spec.json"], log, env=env, timeout=7200)
    ui_seconds = time.perf_counter() - t_ui
    ui = json.loads((out / "ui.json").read_text())
    report = analyse(out, ui)
    report.update(blender=version, ui_seconds=ui_seconds, total_seconds=time.perf_counter() - t_all,
                  window=a.size, machine=machine())
    (out / "report.json").write_text(json.dumps(report, indent=1))
    (out / "report.md").write_text(markdown(report))
    print((out / "report.md").read_text())
    if report["failures"]:
        print("FAILED:\n  " + "\n  ".join(report["failures"]))
        return 1
    return 0


def machine():
    return {"cpus": os.cpu_count(), "load_average": list(os.getloadavg())}


def save_png(img, path):
    from PIL import Image
    Image.fromarray(np.ascontiguousarray(img[..., :3])).save(path)


def load_png(path):
    from PIL import Image
    return np.asarray(Image.open(path).convert("RGB"))


def analyse(out, ui):
    failures = list(ui.get("errors", []))
    rows = []
    for s in ui["scenes"]:
        name = s["name"]
        row = {k: s.get(k) for k in ("first_image_s", "final_s", "first_sync_s", "levels", "light_move",
                                     "world_baked_during_run")}
        row["name"] = name
        shots = {}
        for state in ("before", "after"):
            shot = s.get(f"shot_{state}")
            if not shot:
                continue
            full = read_xwd(out / shot["file"])
            save_png(full, out / f"{name}_screen_{state}.png")
            crop = crop_region(full, shot)
            save_png(crop, out / f"{name}_viewport_{state}.png")
            ps = s.get("pixel_size", 1)
            if ps > 1:  # one image pixel per ps x ps screen pixels: compare at the image's resolution
                hh, ww = crop.shape[0] // ps * ps, crop.shape[1] // ps * ps
                crop = crop[:hh, :ww].reshape(hh // ps, ps, ww // ps, ps, 3).mean((1, 3)).round().astype(np.uint8)
            (out / shot["file"]).unlink()
            shots[state] = crop
        renders = {st: load_png(out / s[f"render_{st}"]["file"]) for st in ("before", "after") if s.get(f"render_{st}")}
        row["render_seconds"] = {st: s[f"render_{st}"]["seconds"] for st in renders}
        for st, img in shots.items():
            if st in renders:
                if renders[st].shape != img.shape:
                    failures.append(f"{name} {st}: viewport {img.shape} vs render {renders[st].shape}")
                    continue
                c = compare(img, renders[st])
                row[f"vs_render_{st}"] = c
                if not c["correlation"] >= CORRELATION_MIN or c["mean_abs"] > MEAN_ABS_MAX:
                    failures.append(f"{name} {st}: viewport vs final render {c}")
        if "before" in shots and "after" in shots and s.get("light_move"):
            a, b = shots["before"].astype(float), shots["after"].astype(float)
            changed = np.abs(a - b).max(-1) > 8
            row["move"] = {"changed_pixels": float(changed.mean()),
                           "mean_abs_where_changed": float(np.abs(a - b)[changed].mean()) if changed.any() else 0.0}
            if len(renders) == 2:
                row["move"]["after_vs_render_before"] = compare(shots["after"], renders["before"])["correlation"]
                row["move"]["before_vs_render_after"] = compare(shots["before"], renders["after"])["correlation"]
            visible = row["move"]["mean_abs_where_changed"] >= MOVE_MIN and changed.mean() > 0.001
            if name != "many_lights":  # one of 10,000 tiny lights: the move is measured, barely visible
                if not visible:
                    failures.append(f"{name}: the light's move is not visible {row['move']}")
                own = (row["vs_render_after"]["correlation"] > row["move"]["after_vs_render_before"]
                       and row["vs_render_before"]["correlation"] > row["move"]["before_vs_render_after"])
                if len(renders) == 2 and not own:
                    failures.append(f"{name}: each screenshot should match its own state's render best {row}")
        if s.get("material_preview"):
            full = read_xwd(out / s["material_preview"]["file"])
            (out / s["material_preview"]["file"]).unlink()
            crop = crop_region(full, s["material_preview"])
            save_png(crop, out / f"{name}_material_preview.png")
            row["material_preview"] = {"std": float(luminance(crop).std()),
                                       "waited_s": s["material_preview"]["waited_s"]}
            if "before" in shots:
                row["material_preview"]["vs_rendered"] = compare(crop, shots["before"])["correlation"]
            if luminance(crop).std() < 5.0:
                failures.append(f"{name}: Material Preview drew a blank image")
        rows.append(row)
    thumbs = ui.get("thumbnails", {})
    for name, t in thumbs.items():
        img = load_png(out / t["file"])
        t["mean"] = float(img.mean())
        if img.mean() < 2.0:
            failures.append(f"thumbnail {name} is black")
    return {"scenes": rows, "thumbnails": thumbs, "gpu": ui.get("gpu"), "region": ui.get("region"),
            "failures": failures, "blender_in_window": ui.get("blender")}


def markdown(r):
    g = r["region"]["region"] if r.get("region") else None
    lines = ["# Viewport test (make test-viewport)", "",
             f"{r['blender']} in a real window ({r['window']}; viewport region {g[2]}x{g[3]} px) under Xvfb, "
             f"OpenGL: {r['gpu']['renderer'] if r.get('gpu') else '?'}; {r['machine']['cpus']} cores, shared "
             f"(load average at the end {r['machine']['load_average'][0]:.1f}); run {r['total_seconds']:.0f} s "
             f"(window {r['ui_seconds']:.0f} s).", "",
             f"Checks: refined viewport vs the F12 render of the same view: correlation >= {CORRELATION_MIN}, "
             f"mean |difference| <= {MEAN_ABS_MAX} levels; a moved light visible; Material Preview not blank; "
             f"thumbnails not black.", "",
             "| scene | first image s | refined s | light move: first image s | refined s | vs render (before / after) "
             "| move: changed px, mean diff |",
             "|---|---|---|---|---|---|---|"]
    for s in r["scenes"]:
        lm = s.get("light_move") or {}
        vb, va = s.get("vs_render_before"), s.get("vs_render_after")
        fmt = lambda c: f"{c['correlation']:.4f} ({c['mean_abs']:.2f})" if c else "-"  # noqa: E731
        mv = s.get("move")
        moved = "-" if not mv else f"{mv['changed_pixels'] * 100:.1f}%, {mv['mean_abs_where_changed']:.1f}"
        lines.append(f"| {s['name']} | {s['first_image_s']:.2f} | {s['final_s']:.1f} | "
                     f"{lm.get('first_image_s', float('nan')):.3f} | {lm.get('final_s', float('nan')):.1f} | "
                     f"{fmt(vb)} / {fmt(va)} | {moved} |")
    lines += ["", "Thumbnails (Blender's preview render, Lightcuts with the thumbnail settings):", ""]
    for name, t in r["thumbnails"].items():
        lines.append(f"- {name}: {t['size'][0]}x{t['size'][1]}, render {t['render_s']:.2f} s, error ratio "
                     f"{t['error_ratio']}, world {t['world']['kind'] if t.get('world') else '?'}, mean {t['mean']:.1f}")
    for s in r["scenes"]:
        if s.get("material_preview"):
            mp = s["material_preview"]
            lines.append(f"\nMaterial Preview ({s['name']}, EEVEE): luminance std {mp['std']:.1f}, correlation with "
                         f"Rendered {mp.get('vs_rendered', float('nan')):.3f} (after {mp['waited_s']:.0f} s).")
    lines += ["", "Failures: " + ("none" if not r["failures"] else "; ".join(r["failures"]))]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
