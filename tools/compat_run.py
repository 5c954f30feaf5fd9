"""Compatibility run: the extension zip in other Blender versions and in a real `blender` binary,
rendering the same scenes as the primary bpy module (5.0.1, the project's .venv) and compared
with it pixel by pixel (`make test-compat`).

Each target installs the zip the way its users do (bpy: extensions.package_install_files; binary:
`blender --command extension install-file`), generates the sample scenes itself with
sample_blends/make_scenes.py (Blender 4.x cannot open files saved by 5.x), and renders:

- cornell_box and spot_and_sun, frame 1, LIGHTCUTS and REFERENCE (50% resolution);
- the animated scene at frames 2, 5 and 2 again (binary: `-f 2`, `-f 5`, `-f 2`, and `-s 2 -e 3 -a`).

The binary renders with the farm command line, `blender -b scene.blend -E LIGHTCUTS -o //out_
-F OPEN_EXR_MULTILAYER -f N`, and the EXR is found through the `Saved: '...'` line it prints.

usage (primary venv): python tools/compat_run.py --bpy 4.2.23=PYTHON --bpy 5.3.0=PYTHON
                      --binary trixie=tools/blender_cli.sh [--out out/compat] [--only NAME]
       (worker, inside a bpy venv): python tools/compat_run.py --worker JOBS.json
"""
import argparse
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
TOOLS = ROOT / "tools"
MAKE_SCENES = ROOT / "sample_blends" / "make_scenes.py"
STILLS = ("cornell_box", "spot_and_sun")
INTEGRATORS = ("LIGHTCUTS", "REFERENCE")
FRAMES = ((2, ""), (3, ""), (5, ""), (2, "_again"))
PERCENT = 50
#: Agreement with the primary render: relative RMS difference of Combined over the image
#: (RMS(a - b) / mean(b)) and the largest per-pixel difference relative to the image's peak.
TOL_REL_RMS = 1e-3
TOL_REL_MAX = 1e-2


def jobs():
    out = [dict(scene=s, integrator=i, frame=1, tag=f"{s}_{i}_f1") for s in STILLS for i in INTEGRATORS]
    out += [dict(scene="animated", integrator="LIGHTCUTS", frame=f, tag=f"animated_LIGHTCUTS_f{f}{sfx}")
            for f, sfx in FRAMES]
    return out


# --- worker: runs inside a bpy venv (no OpenEXR there; only bpy and numpy) ---------------------

def worker(spec_path):
    spec = json.loads(pathlib.Path(spec_path).read_text())
    os.environ["BLENDER_USER_RESOURCES"] = spec["user"]
    sys.path.insert(0, str(TOOLS))
    import blender_env
    import bpy
    blender_env.install_extension(spec["zip"])
    compat = blender_env.compat
    results = []
    for job in spec["jobs"]:
        bpy.ops.wm.open_mainfile(filepath=str(pathlib.Path(spec["scenes"]) / f"{job['scene']}.blend"))
        sc = bpy.context.scene
        sc.render.engine = 'LIGHTCUTS'
        sc.lightcuts.integrator = job["integrator"]
        sc.lightcuts.samples = 1  # bit-for-bit comparisons of one sample (the default is 128, adaptive)
        sc.lightcuts.adaptive_threshold = 0.0
        compat.set_file_format(sc.render.image_settings, 'OPEN_EXR_MULTILAYER')
        sc.frame_set(job["frame"])  # what `-f N` does
        path = str(pathlib.Path(spec["out"]) / f"{job['tag']}.exr")
        sc.render.filepath = path
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        results.append(dict(job, exr=path, seconds=time.perf_counter() - t0))
    pathlib.Path(spec["result"]).write_text(json.dumps(dict(
        blender=bpy.app.version_string, python=sys.version.split()[0], results=results)))
    blender_env.shutdown()  # last: bpy 4.2 crashes at exit, shutdown() leaves with os._exit there


# --- driver (primary venv) ------------------------------------------------------------------

def run(cmd, log, **kw):
    t0 = time.perf_counter()
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    with open(log, "a") as f:
        f.write(f"$ {' '.join(map(str, cmd))}\n{p.stdout}\n{p.stderr}\n[exit {p.returncode}, "
                f"{time.perf_counter() - t0:.1f} s]\n")
    if p.returncode != 0:
        raise RuntimeError(f"{cmd[0]} ... failed (exit {p.returncode}), see {log}:\n{p.stderr[-2000:]}")
    return p.stdout


def fresh(path):
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


def bpy_target(name, python, zip_path, out, cache):
    d = fresh(out / name)
    user = fresh(cache / "compat" / f"user-{name}")
    scenes = d / "scenes"
    log = d / "log.txt"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    t0 = time.perf_counter()
    run([python, MAKE_SCENES, *STILLS, "animated", "--out", scenes, "--percent", PERCENT], log, env=env)
    spec = d / "jobs.json"
    spec.write_text(json.dumps(dict(user=str(user), zip=str(zip_path), scenes=str(scenes), out=str(d),
                                    jobs=jobs(), result=str(d / "result.json"))))
    run([python, __file__, "--worker", spec], log, env=env)
    res = json.loads((d / "result.json").read_text())
    res.update(kind="bpy module", seconds=time.perf_counter() - t0)
    return res


SAVED = re.compile(r"^Saved: '(.+)'", re.M)


def binary_target(name, wrapper, zip_path, out, cache):
    """A `blender` executable behind a wrapper (`WRAPPER run ARGS` = `blender ARGS`)."""
    d = fresh(out / name)
    # Scenes and user resources must be visible inside the chroot: under the checkout or LC_CACHE.
    user = fresh(cache / "compat" / f"user-{name}")
    scenes = d / "scenes"
    log = d / "log.txt"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user), LC_CACHE=str(cache))
    wrapper = str((ROOT / wrapper) if not os.path.isabs(wrapper) else wrapper)
    t0 = time.perf_counter()
    version = run([wrapper, "run", "--version"], log, env=env).splitlines()[0]
    run([wrapper, "run", "--command", "extension", "install-file", "-r", "user_default", "-e", zip_path], log, env=env)
    run([wrapper, "run", "-b", "--python", MAKE_SCENES, "--", *STILLS, "animated", "--out", scenes,
         "--percent", PERCENT], log, env=env)
    pyver = run([wrapper, "run", "-b", "--python-expr", "import sys; print('PY', sys.version.split()[0])"],
                log, env=env)
    python = re.search(r"^PY (\S+)", pyver, re.M).group(1)

    def farm(blend, args, integrator):
        # The farm command line; the integrator is a scene setting, REFERENCE set by --python-expr.
        # One sample, no adaptive sampling, as the bpy targets render (the worker above).
        expr = ["--python-expr", f"import bpy; lc = bpy.context.scene.lightcuts; lc.integrator = '{integrator}'; "
                                 f"lc.samples = 1; lc.adaptive_threshold = 0.0"]
        t1 = time.perf_counter()
        stdout = run([wrapper, "run", "-b", scenes / f"{blend}.blend", "-E", "LIGHTCUTS", *expr,
                      "-o", f"//{args[0]}", "-F", "OPEN_EXR_MULTILAYER", *args[1:]], log, env=env)
        saved = SAVED.findall(stdout)
        if not saved:
            raise RuntimeError(f"no \"Saved: '...'\" line in the output of {blend} {args}, see {log}")
        return saved, time.perf_counter() - t1

    results = []
    for job in jobs():
        saved, secs = farm(job["scene"], [f"{job['tag']}_", "-f", str(job["frame"])], job["integrator"])
        results.append(dict(job, exr=saved[0], seconds=secs, command="-f"))
    saved, secs = farm("animated", ["anim_", "-s", "2", "-e", "3", "-a"], "LIGHTCUTS")
    for frame, path in zip((2, 3), saved):
        results.append(dict(scene="animated", integrator="LIGHTCUTS", frame=frame, tag=f"animated_anim_f{frame}",
                            exr=path, seconds=secs / 2, command="-s 2 -e 3 -a"))
    return dict(blender=version.replace("Blender ", ""), python=python, kind="binary (chroot)",
                results=results, seconds=time.perf_counter() - t0, saved_lines=len(SAVED.findall(
                    pathlib.Path(log).read_text())))


def combined(path):
    sys.path.insert(0, str(TOOLS))
    from exr_io import read_exr
    return read_exr(path)["Combined"][..., :3]


def diff(a, b):
    import numpy as np
    if a.shape != b.shape:
        return dict(shape=f"{a.shape} vs {b.shape}", rel_rms=float("inf"), rel_max=float("inf"))
    d = a - b
    return dict(rel_rms=float(np.sqrt(np.mean(d * d)) / max(float(np.mean(np.abs(b))), 1e-12)),
                rel_max=float(np.max(np.abs(d)) / max(float(np.max(np.abs(b))), 1e-12)),
                identical=bool(np.array_equal(a, b)))


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker")
    ap.add_argument("--bpy", action="append", default=[], help="NAME=PYTHON of a venv with bpy")
    ap.add_argument("--binary", action="append", default=[], help="NAME=WRAPPER (`WRAPPER run` = blender)")
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "compat")
    ap.add_argument("--cache", type=pathlib.Path,
                    default=pathlib.Path(os.environ.get("LC_CACHE", "/var/cache/lightcuts")))
    ap.add_argument("--zip", type=pathlib.Path)
    ap.add_argument("--only", action="append", help="run only these targets (and the primary)")
    a = ap.parse_args(argv)
    if a.worker:
        return worker(a.worker)
    t_all = time.perf_counter()
    sys.path.insert(0, str(TOOLS))
    zip_path = (a.zip or sorted((ROOT / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)[-1]).resolve()
    out = a.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    # One copy for every target: the zip in dist/ may be rebuilt while the run goes on.
    zip_path = pathlib.Path(shutil.copy2(zip_path, out / zip_path.name))
    targets = {"primary": bpy_target("primary", sys.executable, zip_path, out, a.cache)}
    for spec in a.bpy + a.binary:
        name, tool = spec.split("=", 1)
        if a.only and name not in a.only:
            continue
        fn = bpy_target if spec in a.bpy else binary_target
        try:
            targets[name] = fn(f"bpy-{name}" if fn is bpy_target else name, tool, zip_path, out, a.cache)
        except Exception as e:  # report the failure, keep going with the other targets
            targets[name] = dict(error=str(e), results=[])
        print(f"{name}: {targets[name].get('blender', 'FAILED')} in {targets[name].get('seconds', 0):.1f} s",
              flush=True)
    # Compare every render with the primary render of the same scene, integrator and frame.
    prim = {(r["scene"], r["integrator"], r["frame"]): r for r in targets["primary"]["results"]
            if not r["tag"].endswith("_again")}
    failures, rows = [], []
    for name, t in targets.items():
        if "error" in t:
            failures.append(f"{name}: {t['error']}")
            continue
        imgs = {}
        for r in t["results"]:
            img = imgs[r["tag"]] = combined(r["exr"])
            if name != "primary":
                ref = prim[(r["scene"], r["integrator"], r["frame"])]
                m = diff(img, combined(ref["exr"]))
                ok = m["rel_rms"] <= TOL_REL_RMS and m["rel_max"] <= TOL_REL_MAX
                r.update(m, ok=ok)
                rows.append((name, t["blender"], r["tag"], r.get("command", "frame_set"), m, ok))
                if not ok:
                    failures.append(f"{name} {r['tag']}: rel RMS {m['rel_rms']:.2e}, rel max {m['rel_max']:.2e}")
        # Frames: the same frame twice is identical; different frames differ.
        f2, f5, again = (imgs.get(f"animated_LIGHTCUTS_f{s}") for s in ("2", "5", "2_again"))
        frames = dict(same_frame_identical=bool(diff(f2, again)["identical"]),
                      f2_vs_f5_rel_rms=diff(f5, f2)["rel_rms"])
        if "animated_anim_f2" in imgs:
            frames["anim_f2_identical_to_f2"] = bool(diff(imgs["animated_anim_f2"], f2)["identical"])
            frames["anim_f3_between"] = diff(imgs["animated_anim_f3"], f2)["rel_rms"] > 0
        t["frames"] = frames
        if not frames["same_frame_identical"]:
            failures.append(f"{name}: frame 2 rendered twice differs")
        if frames["f2_vs_f5_rel_rms"] < 0.05:
            failures.append(f"{name}: frames 2 and 5 do not differ ({frames['f2_vs_f5_rel_rms']:.2e})")
        for k in ("anim_f2_identical_to_f2", "anim_f3_between"):
            if k in frames and not frames[k]:
                failures.append(f"{name}: {k} failed")
    total = time.perf_counter() - t_all
    lines = ["# Compatibility run", "",
             f"Zip `{zip_path.name}`; primary bpy {targets['primary']['blender']}; {PERCENT}% resolution; "
             f"tolerance: relative RMS <= {TOL_REL_RMS:g} and relative max <= {TOL_REL_MAX:g} against the primary "
             f"render; total {total:.0f} s.", "",
             "| target | Blender | Python | kind | seconds | frames: same frame twice identical | f2 vs f5 rel RMS |",
             "|---|---|---|---|---|---|---|"]
    for name, t in targets.items():
        if "error" in t:
            lines.append(f"| {name} | FAILED | | | | | |")
            continue
        fr = t["frames"]
        lines.append(f"| {name} | {t['blender']} | {t['python']} | {t['kind']} | {t['seconds']:.1f} | "
                     f"{fr['same_frame_identical']} | {fr['f2_vs_f5_rel_rms']:.3f} |")
    lines += ["", "| target | render | how | identical | rel RMS | rel max | ok |", "|---|---|---|---|---|---|---|"]
    for name, ver, tag, how, m, ok in rows:
        lines.append(f"| {name} ({ver}) | {tag} | {how} | {m.get('identical')} | {m['rel_rms']:.2e} | "
                     f"{m['rel_max']:.2e} | {'yes' if ok else 'NO'} |")
    if failures:
        lines += ["", "## Failures", ""] + [f"- {f}" for f in failures]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    (out / "report.json").write_text(json.dumps(dict(targets=targets, failures=failures, seconds=total,
                                                     tolerance=dict(rel_rms=TOL_REL_RMS, rel_max=TOL_REL_MAX)),
                                                indent=2, default=str))
    print("\n".join(lines))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]) or 0)
