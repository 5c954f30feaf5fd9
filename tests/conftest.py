"""Test session: bpy with a private user directory and the built extension installed
into it with Blender's own installer (as a user would), never imported by path."""
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "tests"))

import blender_env  # noqa: E402  (must come before bpy)


@pytest.fixture(scope="session")
def addon():
    return blender_env.install_extension()


@pytest.fixture
def empty_scene(addon):
    """A new scene whose Light Paths ask for direct light only (scenes.direct_light_only)."""
    import scenes
    return scenes.direct_light_only(blender_env.empty_scene())
