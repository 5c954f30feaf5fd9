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


#: Blender's Linux builds target glibc 2.28 (the VFX reference platform), and Blender's
#: extension installer does not check a wheel's glibc tag: every bundled wheel must run there.
MAX_GLIBC = (2, 28)


def glibc_needed(wheel_name):
    """The newest glibc a wheel's platform tags accept ((2, 17) for manylinux2014), or None."""
    import re
    tags = wheel_name[:-4].split("-")[-1].split(".")
    versions = [(2, 17) if t.startswith("manylinux2014") else (int(m[1]), int(m[2]))
                for t in tags for m in [re.match(r"manylinux_(\d+)_(\d+)_", t)] if m or t.startswith("manylinux2014")]
    return min(versions) if versions else None


def main(wheel_dir, out_dir):
    wheel_dir, out_dir = pathlib.Path(wheel_dir), pathlib.Path(out_dir)
    wheels = sorted(wheel_dir.glob("*.whl"))
    needed = ("lightcuts_core-", "embreex-", "openexr-", "opencolorio-")
    for prefix in needed:
        if not any(w.name.lower().startswith(prefix) for w in wheels):
            raise SystemExit(f"missing wheel {prefix}*.whl in {wheel_dir}")
    for w in (w for w in wheels if not w.name.endswith("-any.whl")):
        g = glibc_needed(w.name)
        if g is None or g > MAX_GLIBC:
            raise SystemExit(f"{w.name} needs glibc {g or '(not a manylinux wheel)'}: Blender's Linux builds run on "
                             f"glibc {MAX_GLIBC[0]}.{MAX_GLIBC[1]}; build it for manylinux_2_28 or older")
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
