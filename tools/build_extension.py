"""Stage the add-on with its wheels and build/validate the extension zip with Blender's
own extension builder (bl_pkg/cli/blender_ext.py, run under plain Python).

usage: python tools/build_extension.py WHEEL_DIR OUTPUT_DIR
"""
import pathlib
import shutil
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def blender_ext():
    """Blender's extension builder, found in the bpy module's data without importing bpy."""
    import importlib.util
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("the bpy module is not installed (run `make venv`)")
    base = pathlib.Path(list(spec.submodule_search_locations)[0])
    for cand in sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py")):
        return cand
    raise SystemExit(f"cannot find Blender's blender_ext.py under {base}")


def main(wheel_dir, out_dir):
    wheel_dir, out_dir = pathlib.Path(wheel_dir), pathlib.Path(out_dir)
    wheels = sorted(wheel_dir.glob("*.whl"))
    needed = ("lightcuts_core-", "embreex-", "openexr-")
    for prefix in needed:
        if not any(w.name.lower().startswith(prefix) for w in wheels):
            raise SystemExit(f"missing wheel {prefix}*.whl in {wheel_dir}")
    stage = ROOT / "build" / "extension"
    shutil.rmtree(stage, ignore_errors=True)
    shutil.copytree(ROOT / "lightcuts_addon", stage, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    (stage / "wheels").mkdir()
    for w in wheels:
        shutil.copy2(w, stage / "wheels" / w.name)
    manifest = (ROOT / "blender_manifest.toml").read_text()
    manifest += "wheels = [\n" + "".join(f'  "./wheels/{w.name}",\n' for w in wheels) + "]\n"
    (stage / "blender_manifest.toml").write_text(manifest)
    out_dir.mkdir(parents=True, exist_ok=True)
    tool = str(blender_ext())
    subprocess.run([sys.executable, tool, "build", "--source-dir", str(stage), "--output-dir", str(out_dir)],
                   check=True)
    zips = sorted(out_dir.glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)
    subprocess.run([sys.executable, tool, "validate", str(zips[-1])], check=True)
    print(zips[-1])


if __name__ == "__main__":
    main(*sys.argv[1:3])
