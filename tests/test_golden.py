"""Golden images: every pass of the sample scenes, bit for bit, against digests recorded in
tests/golden/images.json.

A restructuring must not change a single pixel; a change that is meant to change images
re-records the digests in the same commit (`make golden`), so that every image change is
visible in the history. Embree and the core are deterministic for a given CPU, but Embree
picks its code path (SSE/AVX2/AVX-512) at run time: on a machine whose vector extensions
differ from the recording machine's, floating-point results may differ in the last bits,
so there the test falls back to comparing each pass's mean and RMS within 1e-4 (relative).
"""
import hashlib
import json
import os
import pathlib

import numpy as np
import pytest
import scenes

ROOT = pathlib.Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden" / "images.json"
UPDATE = os.environ.get("LC_UPDATE_GOLDEN") == "1"

#: (case name, scene, settings): small renders that reach every integrator and light kind.
CASES = [
    ("cornell_box-lightcuts", "cornell_box", dict(integrator='LIGHTCUTS')),
    ("cornell_box-reference", "cornell_box", dict(integrator='POINTS_REFERENCE')),
    ("cornell_box-indirect", "cornell_box", dict(integrator='LIGHTCUTS', indirect_bounces=2, vpl_count=2000)),
    ("cornell_box-reconstruction", "cornell_box", dict(integrator='RECONSTRUCTION', samples=4)),
    ("spot_and_sun-lightcuts", "spot_and_sun", dict(integrator='LIGHTCUTS', samples=2)),
    ("many_lights-lightcuts", "many_lights", dict(integrator='LIGHTCUTS')),
    ("hdri_objects-lightcuts", "hdri_objects", dict(integrator='LIGHTCUTS')),
    ("sun_sky-reconstruction", "sun_sky", dict(integrator='RECONSTRUCTION', samples=2)),
    # Stochastic lightcuts over the emitters, and the emitter reference.
    ("cornell_box-stochastic", "cornell_box", dict(integrator='STOCHASTIC', samples=4, adaptive_threshold=0.0)),
    ("many_lights-stochastic", "many_lights", dict(integrator='STOCHASTIC', samples=2, adaptive_threshold=0.0)),
    ("hdri_objects-stochastic", "hdri_objects", dict(integrator='STOCHASTIC', samples=2, adaptive_threshold=0.0)),
    ("sun_sky-stochastic-adaptive", "sun_sky", dict(integrator='STOCHASTIC', samples=8, adaptive_threshold=0.05)),
    ("spot_and_sun-reference", "spot_and_sun", dict(integrator='REFERENCE', samples=2, reference_samples=2,
                                                    adaptive_threshold=0.0)),
]
PERCENT = 25


def _isa():
    """The vector extensions Embree chooses between (Linux /proc/cpuinfo flags)."""
    try:
        flags = next(line for line in open("/proc/cpuinfo") if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return "unknown"
    return " ".join(f for f in ("sse4_2", "avx", "avx2", "avx512f", "avx512vl") if f in flags)


def _digest(passes):
    out = {}
    for name in sorted(passes):
        a = np.ascontiguousarray(passes[name], np.float32)
        out[name] = {"sha256": hashlib.sha256(a.tobytes()).hexdigest(), "shape": list(a.shape),
                     "mean": float(a.mean(dtype=np.float64)),
                     "rms": float(np.sqrt(np.mean(np.square(a, dtype=np.float64))))}
    return out


def _render(scene_name, settings):
    import bpy
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{scene_name}.blend"))
    sc = bpy.context.scene
    sc.render.resolution_percentage = PERCENT
    # One sample and no adaptive sampling unless the case says (the digests predate the defaults
    # of 128 samples with adaptive sampling).
    return scenes.render_lightcuts(sc, **{"samples": 1, "adaptive_threshold": 0.0, **settings})


@pytest.fixture(scope="module")
def golden():
    data = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {"isa": _isa(), "cases": {}}
    yield data
    if UPDATE:
        data["isa"] = _isa()
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


@pytest.mark.parametrize("case,scene_name,settings", CASES, ids=[c[0] for c in CASES])
def test_golden_image(addon, golden, case, scene_name, settings):
    got = _digest(_render(scene_name, settings))
    if UPDATE:
        golden["cases"][case] = got
        return
    want = golden["cases"].get(case)
    assert want is not None, f"no golden digest for {case}: record it with `make golden`"
    assert sorted(got) == sorted(want), f"{case}: passes {sorted(got)} != recorded {sorted(want)}"
    same_isa = golden.get("isa") == _isa()
    for name, w in want.items():
        g = got[name]
        assert g["shape"] == w["shape"], f"{case} {name}: shape {g['shape']} != {w['shape']}"
        if same_isa:
            assert g["sha256"] == w["sha256"], (
                f"{case} {name}: image changed (mean {g['mean']:.9g} vs recorded {w['mean']:.9g}, "
                f"rms {g['rms']:.9g} vs {w['rms']:.9g}); if intended, re-record with `make golden`")
        else:
            for k in ("mean", "rms"):
                assert abs(g[k] - w[k]) <= 1e-4 * max(abs(w[k]), 1e-12), f"{case} {name}: {k} {g[k]} != {w[k]}"
