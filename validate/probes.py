"""Diagnosis probes behind the README's explanations of the validate table (not part of the suite):

    .venv/bin/python validate/probes.py filter      # how far from the pixel centre Cycles' 0.01-px filter samples
    .venv/bin/python validate/probes.py touching    # how much light Cycles lets through a surface a light lies on
    .venv/bin/python validate/probes.py pixels SCENE [--engine reference]
                                                    # which pixels carry a validate scene's squared error

`filter`: a white half-plane whose edge is swept across pixel centres (-0.2 .. +0.2 pixel), Cycles at
1024 samples; a pixel's value is the fraction of its samples on the white side. `touching`: a disk light
lying in a ceiling plane and a point light on a sphere's bottom pole, at five heights, each against the
same light 1 mm lower. `pixels`: the relative RMSE of a validate run's engine image against its Cycles
truth with its worst 0, 2, 10, 50 pixels left out, and those pixels (after `make validate`).
"""
import argparse
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))


def _bpy():
    import blender_env
    blender_env.install_extension()
    import bpy
    import scenes
    return blender_env, bpy, scenes


def probe_filter():
    blender_env, bpy, S = _bpy()
    offsets = [-0.2, -0.1, -0.05, -0.02, 0.02, 0.05, 0.1, 0.2]
    for ftype in ("GAUSSIAN", "BLACKMAN_HARRIS"):
        sc = S.new_scene((8, 4))  # ortho 8 units wide: pixel k spans x in [k - 4, k - 3]
        S.direct_light_only(sc)
        white = S.diffuse_material("White", (1.0, 1.0, 1.0))
        for k, d in enumerate(offsets):
            x0 = k - 3.5 + d  # the edge, d pixels right of pixel k's centre; white to its right
            S.add_mesh(f"Half{k}", [(x0, -1, 0), (k - 3.0, -1, 0), (k - 3.0, 1, 0), (x0, 1, 0)], [(0, 1, 2, 3)], white)
        S.add_light('SUN', (0, 0, 5), np.pi, angle=0.0)
        cam = S.add_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))
        cam.data.type, cam.data.ortho_scale = 'ORTHO', 8.0
        S.render_cycles_settings(sc, samples=1024)
        sc.cycles.pixel_filter_type = ftype
        row = S.rgb(S.render_to_exr(sc))[1, :, 0]
        print(f"{ftype} 0.01 px: fraction of samples left of an edge d pixels from the centre (left = black):")
        print("  " + "  ".join(f"d={d:+.2f}: {1.0 - v:.3f}" for d, v in zip(offsets, row)))
    blender_env.shutdown()


def probe_touching():
    blender_env, bpy, S = _bpy()

    def scene(z, drop, kind):
        sc = S.new_scene((24, 24))
        S.direct_light_only(sc)
        white = S.diffuse_material("White", (0.8, 0.8, 0.8))
        S.add_plane(60.0, white, z=z - 5.0)
        S.add_plane(60.0, white, z=z)  # the ceiling the light lies in
        if kind == "disk":
            S.add_light('AREA', (0.3, 0.2, z - drop), 2000.0, shape='DISK', size=4.0)
        else:
            bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0.3, 0.2, z + 1.0), segments=16, ring_count=8)
            ob = bpy.context.object
            pole = min((ob.matrix_world @ v.co for v in ob.data.vertices), key=lambda p: p.z)
            S.add_light('POINT', (pole.x, pole.y, pole.z - drop), 2000.0, shadow_soft_size=0.0)
        S.add_camera((0.0, 0.0, z - 0.5), (0.0, 0.0, z - 5.0), lens=20)
        return sc

    for kind in ("disk", "point"):
        for z in (2.0, 123.4567, 47.11, -13.3, 0.3):
            on, off = (S.rgb(S.render_cycles(scene(z, drop, kind), samples=32)).mean() for drop in (0.0, 0.001))
            print(f"{kind} light at height {z}: Cycles lets {100 * on / off:.1f}% through (on the surface / 1 mm off)")
    blender_env.shutdown()


def probe_pixels(scene, engine):
    from lightcuts_addon.exr import read_exr
    out = ROOT / "out" / "validate" / scene
    truth = "box" if engine == "default" else "point"  # as validate/run.py's TRUTH
    found = sorted(out.glob(f"cycles_{truth}_*spp_seed0.exr"))
    if not found or not (out / f"{engine}.exr").exists():
        sys.exit(f"no {engine}.exr and Cycles {truth} render in {out}: run `make validate` first")
    ours = read_exr(out / f"{engine}.exr")["Combined"][..., :3]
    ref = read_exr(found[-1])["Combined"][..., :3]
    mean = ref.mean()
    se = ((ours - ref) ** 2).mean(-1)
    order = np.argsort(se.ravel())[::-1]
    for k in (0, 2, 10, 50):
        keep = np.ones(se.size, bool)
        keep[order[:k]] = False
        print(f"worst {k} pixels left out: relative RMSE {np.sqrt(se.ravel()[keep].mean()) / mean:.4f}")
    for i in order[:10]:
        y, x = np.unravel_index(i, se.shape)
        print(f"  pixel (row {y}, column {x}): {engine} {np.round(ours[y, x], 3)}, Cycles {np.round(ref[y, x], 3)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("probe", choices=["filter", "touching", "pixels"])
    ap.add_argument("scene", nargs="?", default="sponza_emitters")
    ap.add_argument("--engine", default="reference", choices=["reference", "lightcuts", "default"])
    a = ap.parse_args()
    if a.probe == "filter":
        probe_filter()
    elif a.probe == "touching":
        probe_touching()
    else:
        probe_pixels(a.scene, a.engine)


if __name__ == "__main__":
    main()
