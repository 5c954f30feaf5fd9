"""Start bpy with a private user directory and install the built extension into it,
the way a user installs it (Preferences > Get Extensions > Install from Disk).

Import this module *before* bpy: BLENDER_USER_RESOURCES is read when bpy starts.
"""
import os
import pathlib
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent

if "bpy" not in __import__("sys").modules and "BLENDER_USER_RESOURCES" not in os.environ:
    import atexit
    import shutil
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="lightcuts-user-")
    # Registered before bpy starts, so it runs after bpy's own exit handlers: the folder (the
    # installed extension, ~85 MB) does not stay behind in the temporary folder.
    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)

import bpy  # noqa: E402


def _load_compat():
    """lightcuts_addon/compat.py (version differences) by path: it needs only bpy, not the add-on."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("lightcuts_compat", ROOT / "lightcuts_addon" / "compat.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


compat = _load_compat()


def extension_zip():
    zips = sorted((ROOT / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)
    if not zips:
        raise SystemExit("no extension zip in dist/: run `make extension`")
    return zips[-1]


def install_extension(zip_path=None):
    """Install and enable the extension; returns the add-on's package module."""
    import importlib
    import sys
    module = "bl_ext.user_default.lightcuts"
    zip_path = pathlib.Path(zip_path or extension_zip()).resolve()
    if module not in sys.modules:
        r = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                     enable_on_install=True)
        if r != {'FINISHED'}:
            raise RuntimeError(f"installing {zip_path} failed: {r}")
    if not hasattr(bpy.types.Scene, "lightcuts"):
        # Installed but disabled (e.g. after factory settings): enable it like the Preferences do.
        bpy.ops.preferences.addon_enable(module=module)
    return importlib.import_module(module)


def is_module():
    """bpy as a Python module (not inside a `blender` executable)."""
    return not os.path.basename(bpy.app.binary_path or "").lower().startswith("blender")


def shutdown():
    """End a bpy-module process cleanly. bpy 4.2 crashes at interpreter exit (SIGSEGV) once the
    extension has been installed, even after disabling it: there, flush and leave with os._exit(0)
    (call this last). Module only: a `blender` binary exits by itself and keeps its preferences."""
    import sys
    if not is_module():
        return
    if "bl_ext.user_default.lightcuts" in sys.modules:
        bpy.ops.preferences.addon_disable(module="bl_ext.user_default.lightcuts")
    if bpy.app.version < (4, 3, 0):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


def empty_scene():
    """A new empty file, keeping the add-on enabled (unlike factory settings)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    install_extension()
    return bpy.context.scene


def black_world(scene):
    """A world that emits nothing (new worlds default to a grey background)."""
    world = bpy.data.worlds.new("Black")
    bg = compat.ensure_shader_tree(world).nodes.get("Background")  # Blender < 5: worlds start without nodes
    if bg is not None:
        bg.inputs["Color"].default_value = (0, 0, 0, 1)
        bg.inputs["Strength"].default_value = 0.0
    world.color = (0, 0, 0)
    scene.world = world
    return world
