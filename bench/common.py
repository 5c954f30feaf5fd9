"""Shared pieces of the benchmarks: set-up, timed renders, shadow-ray record/replay, errors."""
import contextlib
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import blender_env  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from exr_io import read_exr  # noqa: E402

RESULTS = ROOT / "bench" / "results"


def addon():
    return blender_env.install_extension()


def open_scene(name, percent=100):
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
    sc = bpy.context.scene
    sc.render.engine = 'LIGHTCUTS'
    sc.render.resolution_percentage = percent
    return sc


def render(sc, lc, **settings):
    """Render with the engine; returns (rgb image (h, w, 3), stats dict, wall seconds)."""
    for k, v in settings.items():
        setattr(sc.lightcuts, k, v)
    path = pathlib.Path(tempfile.mkdtemp(prefix="lc-bench-")) / "r.exr"
    sc.render.image_settings.media_type = 'MULTI_LAYER_IMAGE'
    sc.render.image_settings.file_format = 'OPEN_EXR_MULTILAYER'
    sc.render.image_settings.color_depth = '32'
    sc.render.filepath = str(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    wall = time.perf_counter() - t0
    return read_exr(path)["Combined"][..., :3], dict(lc.engine.LAST_STATS), wall


def relative_error(img, ref):
    """Per-pixel relative error of the channel mean; pixels darker than 1% of the image
    mean are measured against that floor (absolute error relative to the mean)."""
    a, b = img.mean(-1), ref.mean(-1)
    return np.abs(a - b) / np.maximum(b, 0.01 * b.mean())


@contextlib.contextmanager
def recorded_shadow_rays(lc, limit=8_000_000):
    """Record (tracer, origins, directions, tfar) of the shadow-ray batches of a render."""
    Tracer = lc.tracer.Tracer
    original = Tracer.occluded
    batches = []
    count = [0]

    def recording(self, o, d, t):
        if count[0] < limit:
            batches.append((self, o.copy(), d.copy(), t.copy()))
            count[0] += len(t)
        return original(self, o, d, t)

    Tracer.occluded = recording
    try:
        yield batches
    finally:
        Tracer.occluded = original


def embree_alone_seconds_per_ray(lc, batches):
    """Seconds per ray of embreex alone on recorded batches (same scenes, same thread split)."""
    n = sum(len(b[3]) for b in batches)
    if n == 0:
        return float("nan")
    pool = lc.tracer.thread_pool()
    for tracer, *_ in batches:
        tracer._pool = pool  # the render's pool is shut down; same thread count
    t0 = time.perf_counter()
    for tracer, o, d, t in batches:
        lc.tracer.Tracer.occluded(tracer, o, d, t)
    dt = time.perf_counter() - t0
    pool.shutdown()
    return dt / n
