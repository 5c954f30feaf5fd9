"""Render borders give the full render's pixels: the farm's tiled stills (farm/flamenco/scripts/
lightcuts-tiles.js) render one still as border tiles with crop and merge them, and the merged image
must be the single-machine render bit for bit.

The engine's tiles start at the region's origin. Along the engine's tile grid (borders whose edges
are multiples of `tile_size` from the bottom left, or the image edge) a border renders exactly the
full render's engine tiles, so every integrator gives the same bits. The Reconstruction integrator
lays out its blocks and corner samples per engine tile (and fits its corner camera to the tile's
rays), so elsewhere its pixels may differ in the last bits; lightcuts and the reference shade each
pixel on its own and match for any border.
"""
import pathlib

import bpy
import numpy as np
import pytest
import scenes as S

ROOT = pathlib.Path(__file__).resolve().parent.parent
TILE = 16


def _scene():
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "cornell_box.blend"))
    sc = bpy.context.scene
    sc.render.resolution_percentage = 25  # 64 x 64
    sc.lightcuts.tile_size = TILE
    return S.one_sample(sc)


def _render(sc, border=None):
    """All passes; border = (x0, y0, x1, y1) in pixels from the bottom left, cropped."""
    r = sc.render
    r.use_border = border is not None
    r.use_crop_to_border = True
    if border:
        w = r.resolution_x * r.resolution_percentage // 100
        h = r.resolution_y * r.resolution_percentage // 100
        x0, y0, x1, y1 = border
        # Blender takes int(fraction * size): half a pixel inside, as the farm's job type does.
        r.border_min_x, r.border_min_y = (x0 + 0.5) / w, (y0 + 0.5) / h
        r.border_max_x = 1.0 if x1 >= w else (x1 + 0.5) / w
        r.border_max_y = 1.0 if y1 >= h else (y1 + 0.5) / h
    return S.render_to_exr(sc)


def _assert_same_pixels(full, part, border):
    x0, y0, x1, y1 = border
    h = full["Combined"].shape[0]
    assert set(part) == set(full)
    for name, img in full.items():
        want = img[h - y1:h - y0, x0:x1]  # EXR rows run from the top
        got = part[name]
        assert got.shape == want.shape, (name, got.shape, want.shape)
        assert np.array_equal(got.astype(np.float32).view(np.uint32), want.astype(np.float32).view(np.uint32)), \
            f"{name}: {int(np.any(got != want, axis=-1).sum())} pixels differ in border {border}"


@pytest.mark.parametrize("integrator,samples", [("LIGHTCUTS", 1), ("RECONSTRUCTION", 4)])
def test_tiles_on_the_engine_grid_equal_the_full_render(empty_scene, integrator, samples):
    sc = _scene()
    sc.lightcuts.integrator, sc.lightcuts.samples = integrator, samples
    full = _render(sc)
    assert full["Combined"].shape[:2] == (64, 64)
    # A 2 x 2 farm split of a 64-pixel image on a 16-pixel grid, uneven on purpose (16 + 48).
    for border in ((0, 0, 16, 32), (16, 0, 64, 32), (0, 32, 16, 64), (16, 32, 64, 64)):
        _assert_same_pixels(full, _render(sc, border), border)
    assert float(full["Combined"][..., :3].max()) > 0


def test_lightcuts_any_border_equals_the_full_render(empty_scene):
    sc = _scene()
    sc.lightcuts.integrator, sc.lightcuts.samples = 'LIGHTCUTS', 1
    full = _render(sc)
    border = (5, 9, 43, 50)  # off the tile grid on every side
    _assert_same_pixels(full, _render(sc, border), border)
