"""Command line: `python -m lightcuts_addon.compare scene.blend ...` (see the package doc)."""
import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

from .report import SUMMARY_HEADER, markdown_table, summary_row, write_summary
from .run import Options, compare


def _floats(s):
    return tuple(float(x) for x in s.split(",") if x)


def _ints(s):
    return tuple(int(x) for x in s.split(",") if x)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m lightcuts_addon.compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("blends", nargs="+", help=".blend file(s)")
    ap.add_argument("--out", help="output folder (default out/compare/<scene>/)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--reference-samples", type=int, default=1024, help="Cycles reference samples (default 1024)")
    g.add_argument("--reference-seconds", type=float, default=0.0, help="Cycles reference time budget instead")
    ap.add_argument("--no-equal-time", action="store_true", help="skip Cycles at Lightcuts' wall time")
    ap.add_argument("--sweep", action="store_true", help="error against time for both engines, with a chart")
    ap.add_argument("--sweep-ratios", type=_floats, default=Options.sweep_ratios)
    ap.add_argument("--sweep-samples", type=_ints, default=Options.sweep_samples)
    ap.add_argument("--percent", type=int, default=0, help="resolution percentage (default: the scene's)")
    ap.add_argument("--summary", help="with several scenes: write compare_cycles.{md,png,json} to this folder")
    ap.add_argument("--readme", help="with --summary: replace the table between the markers in this file")
    ap.add_argument("--zip", help="extension zip to install (default: the newest in dist/)")
    return ap.parse_args(argv)


def main(argv=None):
    """Entry point once bpy runs with the extension installed (this module is then the
    installed copy, bl_ext.user_default.lightcuts.compare)."""
    import bpy
    a = parse_args(sys.argv[1:] if argv is None else argv)
    reports = {}
    for blend in a.blends:
        blend = pathlib.Path(blend).resolve()
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        scene = bpy.context.scene
        out = pathlib.Path(a.out) / blend.stem if a.out and len(a.blends) > 1 else \
            pathlib.Path(a.out or pathlib.Path("out") / "compare" / blend.stem)
        opts = Options(out_dir=str(out), reference_samples=a.reference_samples,
                       reference_seconds=a.reference_seconds, equal_time=not a.no_equal_time, sweep=a.sweep,
                       sweep_ratios=a.sweep_ratios, sweep_samples=a.sweep_samples, percent=a.percent)
        rep = compare(scene, opts)
        reports[rep["scene"]] = rep
        print(markdown_table(SUMMARY_HEADER, [summary_row(rep)]), flush=True)
    if a.summary:
        table, chart = write_summary(reports, a.summary, a.readme)
        print(f"summary: {pathlib.Path(a.summary) / 'compare_cycles.md'}; chart: {chart}")
    return reports


def _bootstrap(argv):
    """`python -m lightcuts_addon.compare`: run bpy with a private user directory, install the
    built extension from dist/ as a user would, and run the installed copy of this module."""
    if "BLENDER_USER_RESOURCES" not in os.environ and os.environ.get("LIGHTCUTS_COMPARE_CHILD") != "1":
        # The package's __init__ has imported bpy already, which reads the variable at start-up:
        # run again in a child with it set (no extension lands in the user's own Blender folders),
        # and remove that user folder (the installed extension, ~85 MB) when the child ends.
        user = tempfile.mkdtemp(prefix="lightcuts-user-")
        env = dict(os.environ, BLENDER_USER_RESOURCES=user, LIGHTCUTS_COMPARE_CHILD="1")
        try:
            code = subprocess.call([sys.executable, "-m", "lightcuts_addon.compare", *argv], env=env)
        finally:
            shutil.rmtree(user, ignore_errors=True)
        raise SystemExit(code)
    import importlib

    import bpy
    a = parse_args(argv)
    root = pathlib.Path(__file__).resolve().parents[2]  # the checkout: lightcuts_addon/compare/__main__.py
    if a.zip:
        zip_path = pathlib.Path(a.zip).resolve()
    else:
        zips = sorted((root / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)
        if not zips:
            raise SystemExit("no extension zip in dist/: run `make extension`")
        zip_path = zips[-1]
    module = "bl_ext.user_default.lightcuts"
    if module not in sys.modules:
        r = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                     enable_on_install=True)
        if r != {'FINISHED'}:
            raise SystemExit(f"installing {zip_path} failed: {r}")
    if not hasattr(bpy.types.Scene, "lightcuts"):
        bpy.ops.preferences.addon_enable(module=module)
    print(f"[compare] extension {zip_path.name} installed into {os.environ.get('BLENDER_USER_RESOURCES')}",
          flush=True)
    importlib.import_module(module + ".compare.__main__").main(argv)


if __name__ == "__main__":
    _bootstrap(sys.argv[1:])

if __name__ == "__main__":
    _bootstrap(sys.argv[1:])
