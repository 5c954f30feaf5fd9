"""What accuracy costs in time, against the truth (issue 13, items 5 and 6): a benchmark.

For every scene (the five sample scenes and the hard ones of bench/convergence_scenes.py):
1. converged Cycles references, direct light only, set as compare/cycles.py's configure_cycles
   sets Cycles (CPU, no denoising, adaptive sampling, guiding or clamping, light tree on, the
   scene's world), one per pixel filter: "point" (width 0.01: pixel centres, the truth of a
   1-sample Lightcuts render) and "box" (1 pixel: the truth of an anti-aliased render), each
   N = 512 samples with seed 0, plus a second render of seed 1 at N/8 samples from which the
   reference's own noise is estimated (compare/metrics.py: var_N = mse(c_M, c_N) / (N/M + 1));
   cached under $LC_CACHE/convergence by a hash of the .blend file, these settings and the
   Blender version;
2. every engine configuration of CONFIGS over its grid of settings, each render in a worker
   process (a crash or a timeout is reported and the benchmark goes on), with its wall time and
   CPU time, relative RMSE against the matching truth raw and with the reference's noise
   variance subtracted (compare/metrics.py relative_rmse_corrected), the relative error of the
   image mean, the pixels above 3x their Cycles value where Cycles is converged, and for
   Lightcuts the core's cost per shadow ray (engine stats core_seconds / shadow_rays);
3. a CSV, one log-log chart per scene, and the time each engine needs to reach 10, 5, 2 and 1%
   relative RMSE (bench/convergence_analysis.py), written to bench/results/ and, with --readme,
   into README.md between the convergence markers.

usage: .venv/bin/python bench/convergence.py [--quick] [--scenes a,b] [--engines a,b]
                                             [--time-cap S] [--readme README.md]
       make convergence [CONVERGENCE_ARGS=--quick]

A new integrator or setting is one line in CONFIGS, e.g.
    EngineConfig("stochastic", "LIGHTCUTS", {"integrator": "STOCHASTIC"}, grid(samples=(1, 4, 16, 64))),
    EngineConfig("adaptive", "LIGHTCUTS", {"integrator": "STOCHASTIC"}, grid(target_error=(0.05, 0.02, 0.01))),
A setting the installed add-on does not have fails that run with a message naming it.
"""
import argparse
import csv
import dataclasses
import hashlib
import importlib.util
import itertools
import json
import math
import os
import pathlib
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
import convergence_analysis as ana  # noqa: E402


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


metrics = _load("lightcuts_compare_metrics", ROOT / "lightcuts_addon" / "compare" / "metrics.py")

RESULTS = ROOT / "bench" / "results"
SCENES_SCRIPT = ROOT / "bench" / "convergence_scenes.py"
MARK = "@@LC-CONVERGENCE "  # prefix of the worker's protocol lines (Blender prints much else)


# --- what is measured ---------------------------------------------------------------------------

def grid(**axes):
    """Every combination of the settings' values, the first axis varying slowest:
    grid(samples=(1, 4), error_ratio=(0.1, 0.02)) -> 4 settings dicts."""
    keys = list(axes)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(axes[k] for k in keys))]


@dataclasses.dataclass
class EngineConfig:
    name: str
    engine: str                # 'LIGHTCUTS' (scene.lightcuts settings) or 'CYCLES' (samples, filter)
    base: dict                 # settings of every run
    runs: list                 # settings dicts, cheap first (a run predicted over the time cap is skipped)
    scenes: tuple = None       # None: every scene
    quick_runs: list = None    # --quick: these instead of `runs` (None: the first of `runs`)


CONFIGS = [
    # The scene as saved: the add-on's defaults wherever the scene does not set a value (what a user gets).
    EngineConfig("default", "LIGHTCUTS", {}, [{}], quick_runs=[{}]),
    EngineConfig("lightcuts", "LIGHTCUTS", {"integrator": "LIGHTCUTS", "adaptive_threshold": 0.0},
                 grid(samples=(1,), error_ratio=(0.1, 0.05, 0.02, 0.01, 0.005))
                 + grid(samples=(4,), error_ratio=(0.1, 0.02, 0.005)) + grid(samples=(16,), error_ratio=(0.1, 0.02)),
                 quick_runs=grid(samples=(1, 4), error_ratio=(0.1, 0.02))),
    EngineConfig("reconstruction", "LIGHTCUTS", {"integrator": "RECONSTRUCTION", "adaptive_threshold": 0.0},
                 grid(samples=(4, 16), error_ratio=(0.02,)), quick_runs=[{"samples": 4}]),
    # Every point light with one shadow ray: the floor left by turning emitters into points.
    EngineConfig("points_reference", "LIGHTCUTS", {"integrator": "POINTS_REFERENCE", "adaptive_threshold": 0.0},
                 grid(samples=(1, 4)),
                 quick_runs=[{"samples": 1}]),
    # Stochastic lightcuts over the emitters themselves (issue 13): error falls with the samples.
    EngineConfig("stochastic", "LIGHTCUTS", {"integrator": "STOCHASTIC", "adaptive_threshold": 0.0},
                 grid(samples=(1, 4, 16, 64, 256)),
                 quick_runs=grid(samples=(1, 16))),
    # Issue 14: the same without BSDF samples (light samples only), on the glossy scenes: what MIS buys.
    EngineConfig("no_bsdf_sampling", "LIGHTCUTS",
                 {"integrator": "STOCHASTIC", "adaptive_threshold": 0.0, "bsdf_sampling": False},
                 grid(samples=(4, 16, 64)), scenes=("glossy_hdri", "veach_plates"), quick_runs=[{"samples": 16}]),
    # What the per-sample cut costs and buys: the error ratio at fixed samples (the sample's cut is chosen
    # under error_ratio x sqrt(samples), at most 0.5: Settings.sample_error_ratio).
    EngineConfig("stochastic_ratio", "LIGHTCUTS", {"integrator": "STOCHASTIC", "adaptive_threshold": 0.0},
                 grid(samples=(16, 64), error_ratio=(0.005, 0.02, 0.1)), quick_runs=[{"samples": 16}]),
    # What the largest cut costs and buys (default 1000): near-field emitters refine the cut to that size.
    EngineConfig("stochastic_cut", "LIGHTCUTS", {"integrator": "STOCHASTIC", "adaptive_threshold": 0.0},
                 grid(samples=(16, 64), max_cut_size=(8, 32, 128)), quick_runs=[{"samples": 16, "max_cut_size": 32}]),
    # Small cuts and many samples (Cycles' operating point: one light sample and one BSDF or cosine sample
    # per eye sample, here four cut nodes): where the cosine samples take the near field of emitters.
    EngineConfig("stochastic_small_cut", "LIGHTCUTS",
                 {"integrator": "STOCHASTIC", "adaptive_threshold": 0.0, "max_cut_size": 4},
                 grid(samples=(16, 64, 256)), quick_runs=[{"samples": 16}]),
    # The defaults with a smaller largest cut, and the small cut with the default adaptive sampling (up to 512
    # samples): what a smaller default would do where the cosine samples take the near field (README, 2026-12-25).
    EngineConfig("default_cut", "LIGHTCUTS", {}, grid(max_cut_size=(32, 128)),
                 scenes=("emissive_cornell", "hdri_objects", "ceiling_strips"), quick_runs=[{"max_cut_size": 32}]),
    EngineConfig("adaptive_small_cut", "LIGHTCUTS", {"integrator": "STOCHASTIC", "max_cut_size": 4, "samples": 512},
                 [{}], scenes=("emissive_cornell",), quick_runs=[{}]),
    # The same with adaptive sampling: at most 256 samples, each pixel until its LC Error is below the target.
    EngineConfig("adaptive", "LIGHTCUTS", {"integrator": "STOCHASTIC", "samples": 256},
                 grid(adaptive_threshold=(0.1, 0.05, 0.02), adaptive_min_samples=(16,)),
                 quick_runs=[{"adaptive_threshold": 0.1}]),
    EngineConfig("cycles", "CYCLES", {"filter": "box"}, grid(samples=(1, 4, 16, 64, 256)),
                 quick_runs=grid(samples=(1, 4, 16))),
    # Cycles without light samples of its emissive meshes (only BSDF directions that meet them): what
    # its BSDF sampling alone does on the emissive scenes.
    EngineConfig("cycles_bsdf_only", "CYCLES", {"filter": "box", "emission_sampling": "NONE"},
                 grid(samples=(4, 16, 64)), scenes=("emissive_cornell",)),
    # Against the exact truth of the point-light scenes: Cycles' own error, and a check of that truth.
    EngineConfig("cycles_point", "CYCLES", {"filter": "point"}, grid(samples=(1, 4, 16, 64, 256)),
                 scenes=("many_lights", "hall_4096")),
]
LIGHTCUTS_NAMES = [c.name for c in CONFIGS if c.engine == "LIGHTCUTS"]
CYCLES_NAMES = [c.name for c in CONFIGS if c.engine == "CYCLES"]


@dataclasses.dataclass
class Scene:
    name: str
    path: pathlib.Path
    reference_samples: int = 512
    generated: bool = False
    exact_point_truth: bool = False  # lit only by point and spot lights of radius 0: REFERENCE is exact


SAMPLE_SCENES = ["cornell_box", "spot_and_sun", "many_lights", "hdri_objects", "sun_sky"]
GENERATED_SCENES = ["emissive_cornell", "ceiling_strips", "area_by_wall", "hdri_courtyard", "hall_4096",
                    "mixed_lights", "glossy_hdri", "veach_plates"]
REFERENCE_SAMPLES = {}  # per-scene overrides of Scene.reference_samples
# Scenes lit only by point and spot lights of radius 0 (no area light, emission or world): their point truth is
# the REFERENCE integrator, exact, where Cycles at 512 samples still has 10-13% noise.
EXACT_POINT_TRUTH = {"many_lights", "hall_4096"}
QUICK_SCENES = ["cornell_box", "area_by_wall"]
# The noise render has N / 2 samples. var ~ 1/spp is an extrapolation, and Cycles' quasi-Monte Carlo sampling
# converges faster than that: from N / 8 the reference's noise came out 6% (cornell_box) to 28% (spot_and_sun)
# above the estimate from two renders of N samples, which would subtract more than the reference's noise.
NOISE_DIVISOR = 2
RESOLVE_FRACTION = 0.5  # errors below half the reference's relative noise count as unresolved
CYCLES_MAX_FRACTION = 2  # Cycles runs up to N / 2 samples (its noise and the reference's are independent and
                         # the reference's is subtracted; closer to N the difference would be mostly noise)


def truth_of(engine, settings):
    """Which reference a run is measured against: 'point' for 1-sample Lightcuts (pixel centres)
    and point-filtered Cycles, 'box' (the pixel's area) for everything else."""
    if engine == "CYCLES":
        return "point" if settings.get("filter") == "point" else "box"
    # A run that does not set `samples` renders the scene's own: the add-on's default (no scene
    # of the benchmark sets it).
    return "point" if int(settings.get("samples", DEFAULT_SAMPLES)) <= 1 else "box"


def _default_samples():
    spec = importlib.util.spec_from_file_location("lc_settings", ROOT / "lightcuts_addon" / "settings.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return int(mod.Settings().samples)


DEFAULT_SAMPLES = _default_samples()


# --- the worker: renders in a process of its own -------------------------------------------------

def worker_main():
    """Read one JSON job per line on stdin, render it, print one protocol line per job."""
    sys.path.insert(0, str(ROOT / "tools"))
    import blender_env
    import bpy
    lc = blender_env.install_extension()
    cycles = importlib.import_module(lc.__name__ + ".compare.cycles")
    exr = importlib.import_module(lc.__name__ + ".exr")
    print(MARK + json.dumps({"hello": bpy.app.version_string}), flush=True)
    state = {"blend": None, "warm": set()}

    def setup(job):
        if state["blend"] != job["blend"]:
            bpy.ops.wm.open_mainfile(filepath=job["blend"])
            sc = bpy.context.scene
            state["blend"], state["world"] = job["blend"], sc.world
            state["saved"] = {p.identifier: getattr(sc.lightcuts, p.identifier)
                              for p in sc.lightcuts.bl_rna.properties if p.identifier != "rna_type"}
            state["emission"] = {m.name: m.cycles.emission_sampling for m in bpy.data.materials}
        sc = bpy.context.scene
        for k, v in state["saved"].items():  # every run starts from the scene as saved
            setattr(sc.lightcuts, k, v)
        for m in bpy.data.materials:
            m.cycles.emission_sampling = state["emission"].get(m.name, m.cycles.emission_sampling)
        s = job["settings"]
        if job["engine"] == "CYCLES":
            cycles.configure_cycles(sc, int(s.get("samples", 1)), int(job.get("seed", 0)), world=state["world"],
                                    pixel_filter=s.get("filter", "box").upper())
            if "emission_sampling" in s:  # Cycles' own light sampling of emissive materials, or none
                for m in bpy.data.materials:
                    m.cycles.emission_sampling = s["emission_sampling"]
        else:
            sc.render.engine = 'LIGHTCUTS'
            sc.world = state["world"]
            for k, v in s.items():
                if not hasattr(sc.lightcuts, k):
                    raise ValueError(f"setting '{k}' does not exist in this build of the add-on")
                try:
                    setattr(sc.lightcuts, k, v)
                except TypeError as e:  # an enum item this build does not have, a wrong type
                    raise ValueError(f"setting {k}={v!r}: {e}") from e
        sc.render.resolution_percentage = int(job.get("percent") or 100)
        return sc

    def render(sc, path):
        s = sc.render.image_settings
        if hasattr(s, "media_type"):
            s.media_type = 'MULTI_LAYER_IMAGE'
        s.file_format, s.color_depth = 'OPEN_EXR_MULTILAYER', '32'
        sc.render.filepath = str(path)
        w0, c0 = time.perf_counter(), time.process_time()
        bpy.ops.render.render(write_still=True)
        return time.perf_counter() - w0, time.process_time() - c0

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="lc-convergence-"))
    for line in sys.stdin:
        job = json.loads(line)
        out = {"id": job["id"]}
        try:
            sc = setup(job)
            warm_key = (job["blend"], job["engine"])
            if warm_key not in state["warm"]:
                # The first render of a process pays one-off costs (kernels, imports, thread pools, the
                # world bake's cache): a small untimed render of the same scene first.
                pct = sc.render.resolution_percentage
                sc.render.resolution_percentage = max(1, pct // 8)
                if job["engine"] == "CYCLES":
                    sc.cycles.samples = 1
                render(sc, tmp / "warm.exr")
                sc = setup(job)
                state["warm"].add(warm_key)
            load = os.getloadavg()[0]
            wall, cpu = render(sc, tmp / "r.exr")
            img = exr.read_exr(tmp / "r.exr", np.float32)["Combined"][..., :3]
            np.save(job["out"], np.ascontiguousarray(img))
            out.update(wall=wall, cpu=cpu, load=load, shape=list(img.shape))
            if job["engine"] == "LIGHTCUTS":
                st = dict(lc.engine.LAST_STATS)
                if "error" in st:
                    raise RuntimeError(st["error"])
                out["stats"] = {k: st.get(k) for k in ("integrator", "point_lights", "shadow_rays",
                                                       "shadow_rays_per_pixel", "core_seconds", "trace_seconds",
                                                       "render_seconds", "samples_per_pixel", "error_ratio")}
                out["warnings"] = st.get("warnings", [])[:5]
        except Exception as e:  # noqa: BLE001 (reported in the results; the next job runs)
            out["error"] = f"{type(e).__name__}: {e}"
        print(MARK + json.dumps(out), flush=True)
    shutil.rmtree(tmp, ignore_errors=True)
    blender_env.shutdown()


class Worker:
    """A bpy process that renders jobs; restarted after a crash or a timeout."""

    def __init__(self, log_path, user_dir):
        self.log_path, self.user_dir = log_path, user_dir
        self.proc = None
        self.version = None
        self._ids = itertools.count()

    def _start(self):
        env = dict(os.environ, BLENDER_USER_RESOURCES=str(self.user_dir), PYTHONUNBUFFERED="1")
        self.log = open(self.log_path, "a")
        self.proc = subprocess.Popen([sys.executable, str(pathlib.Path(__file__).resolve()), "--worker"], cwd=ROOT,
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
                                     text=True, bufsize=1)
        self.lines = queue.Queue()

        def pump(stream, q, log):
            for line in stream:
                if line.startswith(MARK):
                    q.put(json.loads(line[len(MARK):]))
                else:
                    log.write(line)
            q.put(None)

        threading.Thread(target=pump, args=(self.proc.stdout, self.lines, self.log), daemon=True).start()
        hello = self._read(300)
        if not hello or "hello" not in hello:
            self.stop()
            raise RuntimeError(f"the render worker did not start (see {self.log_path})")
        self.version = hello["hello"]

    def _read(self, timeout):
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            return "timeout"

    def ensure(self):
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        return self.version

    def run(self, job, timeout):
        """The job's result dict; {'error': ...} when the worker crashed or timed out."""
        self.ensure()
        job = dict(job, id=next(self._ids))
        self.proc.stdin.write(json.dumps(job) + "\n")
        self.proc.stdin.flush()
        r = self._read(timeout)
        if r == "timeout":
            self.stop()
            return {"error": f"timeout after {timeout:.0f} s (worker stopped)", "status": "timeout"}
        if r is None:
            code = self.proc.wait()
            self.proc = None
            return {"error": f"the render process crashed (exit status {code}; log {self.log_path})",
                    "status": "crashed"}
        return r

    def stop(self):
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()  # our own child, by its handle
            self.proc.wait()
            self.proc = None

    def close(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.stop()
        self.proc = None


# --- references ---------------------------------------------------------------------------------

def file_digest(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def render_cache_path(cache_dir, scene, engine, settings, seed, percent, blender_version, depends=()):
    h = hashlib.sha256()
    for f in (scene.path, ROOT / "lightcuts_addon" / "compare" / "cycles.py", *depends):
        h.update(file_digest(f).encode())
    h.update(json.dumps(dict(engine=engine, settings=settings, seed=seed, percent=percent, blender=blender_version),
                        sort_keys=True).encode())
    stem = f"{scene.name}-{engine.lower()}-{'-'.join(f'{k}{v}' for k, v in sorted(settings.items()))}-seed{seed}"
    return cache_dir / f"{stem}-{h.hexdigest()[:20]}.npy"


def cached_render(worker, scene, engine, settings, seed, percent, cache_dir, timeout, log, what, depends=()):
    """(image, seconds, cached) of one render, cached by a hash of everything it depends on: the
    scene file, compare/cycles.py (how Cycles is set), `depends` (more files), the settings,
    seed, resolution and Blender's version."""
    path = render_cache_path(cache_dir, scene, engine, settings, seed, percent, worker.ensure(), depends)
    meta = path.with_suffix(".json")
    if path.exists() and meta.exists():
        return np.load(path).astype(np.float64), json.loads(meta.read_text())["seconds"], True
    log(f"  {scene.name}: {what}")
    tmp = path.with_name(".partial-" + path.name)
    r = worker.run(dict(blend=str(scene.path), engine=engine, settings=settings, seed=seed, percent=percent,
                        out=str(tmp)), timeout)
    if "error" in r:
        raise RuntimeError(f"{what} of {scene.name} failed: {r['error']}")
    meta.write_text(json.dumps({"scene": scene.name, "blend": str(scene.path), "engine": engine, "settings": settings,
                                "seed": seed, "percent": percent, "blender": worker.version, "seconds": r["wall"]}))
    tmp.rename(path)
    return np.load(path).astype(np.float64), r["wall"], False


@dataclasses.dataclass
class Reference:
    truth: str
    image: np.ndarray
    samples: int          # 0: exact (the REFERENCE integrator on a scene of point lights)
    variance: float       # per pixel and channel, of `image` (its noise)
    sigma: np.ndarray     # per-pixel noise of the channel mean
    seconds: float
    cached: bool
    source: str

    @property
    def relative_noise(self):
        return math.sqrt(self.variance) / float(np.mean(self.image))


def reference(worker, scene, truth, samples, percent, cache_dir, timeout, log):
    """The reference of `scene` for `truth` ('point' or 'box'), from the cache or rendered:
    Cycles at `samples` (seed 0) with its noise from a second seed at samples / NOISE_DIVISOR;
    for the point truth of a scene lit only by point and spot lights of radius 0, the REFERENCE
    integrator (every light, one shadow ray each: exact at pixel centres, no noise)."""
    if truth == "point" and scene.exact_point_truth:
        img, secs, cached = cached_render(worker, scene, "LIGHTCUTS", {"integrator": "REFERENCE", "samples": 1}, 0,
                                          percent, cache_dir, timeout, log, "exact reference (REFERENCE integrator)",
                                          depends=[extension_zip()])
        return Reference(truth, img, 0, 0.0, np.zeros(img.shape[:2]), secs, cached,
                         "Lightcuts REFERENCE (exact: point lights of radius 0)")
    other = max(1, samples // NOISE_DIVISOR)
    imgs = {}
    for name, spp, seed in (("ref", samples, 0), ("other", other, 1)):
        imgs[name] = cached_render(worker, scene, "CYCLES", {"samples": spp, "filter": truth}, seed, percent,
                                   cache_dir, timeout, log, f"Cycles reference ({truth} filter) {spp} spp, seed {seed}")
    (ref, secs, c0), (oth, _, c1) = imgs["ref"], imgs["other"]
    var = metrics.reference_noise_variance(ref, oth, samples, other)
    return Reference(truth, ref, samples, var, ana.pixel_noise_sigma(ref, oth, samples, other), secs, c0 and c1,
                     f"Cycles {samples} spp ({truth} filter), noise from {other} spp of another seed")


def extension_zip():
    zips = sorted((ROOT / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)
    if not zips:
        raise SystemExit("no extension zip in dist/: run `make extension`")
    return zips[-1]


# --- one scene ----------------------------------------------------------------------------------

def predicted_seconds(done, config_name, settings):
    """A run's time predicted from finished runs of the same configuration with the same settings
    but fewer samples: the line through the two with the most samples (a fixed part, export, sync,
    BVH and light tree, plus a part per sample), or from one run, its time scaled by the samples
    (an upper bound); None without such a run."""
    s = int(settings.get("samples", 1))
    rest = {k: v for k, v in settings.items() if k != "samples"}
    pts = []
    for row in done:
        if row["config"] != config_name or not (row["status"] == "ok" or row.get("is_truth")):
            continue
        rs = json.loads(row["settings"])
        n = int(rs.get("samples", 1))
        if {k: v for k, v in rs.items() if k != "samples"} == rest and n < s:
            pts.append((n, row["wall_s"]))
    if not pts:
        return None
    pts.sort()
    (n1, t1), (n2, t2) = pts[-2] if len(pts) > 1 else (0, 0.0), pts[-1]
    if len(pts) == 1:
        return t2 * s / n2
    return t2 + max(t2 - t1, 0.0) / (n2 - n1) * (s - n2)


def measure(img, ref, other_truths):
    """The metrics of one render against its truth (`ref`) and against the box truth."""
    m = {
        "rel_rmse": metrics.relative_rmse(img, ref.image),
        "rel_rmse_corr": metrics.relative_rmse_corrected(img, ref.image, ref.variance),
        "rel_mean_error": metrics.relative_mean_error(img, ref.image),
        "ref_noise": ref.relative_noise,
        "resolve_floor": RESOLVE_FRACTION * ref.relative_noise,
    }
    count, frac, conv = ana.speckles(img, ref.image, ref.sigma)
    m.update(speckles=count, speckle_fraction=frac, converged_fraction=conv)
    box = other_truths.get("box")
    if box is not None and box.image.shape == img.shape:
        m["rel_rmse_corr_box"] = metrics.relative_rmse_corrected(img, box.image, box.variance)
    return m


def run_scene(scene, configs, opts, cache_dir, log):
    logs = opts.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    worker = Worker(logs / f"{scene.name}.log", opts.user_dir)
    rows = []
    renders = opts.out / "renders" / scene.name
    renders.mkdir(parents=True, exist_ok=True)
    base_row = dict(scene=scene.name)
    try:
        refs = {}
        jobs = [(c, {**c.base, **s}) for c in configs if c.scenes is None or scene.name in c.scenes
                for s in (c.quick_runs if opts.quick and c.quick_runs is not None else
                          c.runs[:1] if opts.quick else c.runs)]
        samples = opts.reference_samples or REFERENCE_SAMPLES.get(scene.name, scene.reference_samples)
        for truth in ("point", "box"):
            if any(truth_of(c.engine, s) == truth for c, s in jobs):
                try:
                    refs[truth] = reference(worker, scene, truth, samples, opts.percent, cache_dir,
                                            opts.reference_timeout, log)
                except RuntimeError as e:
                    log(f"  {e}")
                    rows.append(dict(base_row, config="cycles-reference", engine="CYCLES", truth=truth,
                                     status="error", message=str(e)))
        for ref in refs.values():
            log(f"  {ref.truth} truth: {ref.source}, {ref.seconds:.0f} s{' (cached)' if ref.cached else ''}, "
                f"relative noise {100 * ref.relative_noise:.2f}%")
        for config, settings in jobs:
            truth = truth_of(config.engine, settings)
            row = dict(base_row, config=config.name, engine=config.engine,
                       settings=json.dumps(settings, sort_keys=True),
                       samples=int(settings.get("samples", 1)), error_ratio=settings.get("error_ratio", ""),
                       truth=truth)
            label = f"{scene.name}: {config.name} {json.dumps(settings, sort_keys=True)}"
            ref = refs.get(truth)
            skip = None
            if ref is None:
                skip = f"no {truth} reference"
            elif ref.samples == 0 and settings == {"integrator": "REFERENCE", "samples": 1}:
                skip = "it is the truth here"
            elif config.engine == "CYCLES" and ref.samples and row["samples"] * CYCLES_MAX_FRACTION > ref.samples:
                skip = f"more than reference/{CYCLES_MAX_FRACTION} samples"
            else:
                p = predicted_seconds(rows, config.name, settings)
                if p is not None and p > opts.time_cap:
                    skip = f"predicted {p:.0f} s > time cap {opts.time_cap:.0f} s"
            if skip:
                rows.append(dict(row, status="skipped", message=skip))
                if skip == "it is the truth here":  # its time still predicts the same settings at more samples
                    rows[-1].update(wall_s=ref.seconds, is_truth=True)
                log(f"  {label}: skipped ({skip})")
                continue
            out = renders / f"{len(rows):03d}_{config.name}.npy"
            r = worker.run(dict(blend=str(scene.path), engine=config.engine, settings=settings, seed=2,
                                percent=opts.percent, out=str(out)), opts.run_timeout)
            if "error" in r:
                rows.append(dict(row, status=r.get("status", "error"), message=r["error"]))
                log(f"  {label}: FAILED {r['error']}")
                continue
            img = np.load(out).astype(np.float64)
            if not opts.keep_renders:
                out.unlink()
            row.update(status="ok", message="; ".join(r.get("warnings", [])), wall_s=r["wall"], cpu_s=r["cpu"],
                       load1=r["load"])
            if img.shape != ref.image.shape:
                row.update(status="error", message=f"image {img.shape} != reference {ref.image.shape}")
                rows.append(row)
                continue
            row.update(measure(img, ref, refs))
            st = r.get("stats")
            if st:
                rays = st.get("shadow_rays") or 0
                row.update(point_lights=st.get("point_lights"), shadow_rays=rays,
                           shadow_rays_per_pixel=st.get("shadow_rays_per_pixel"), core_s=st.get("core_seconds"),
                           trace_s=st.get("trace_seconds"),
                           core_us_per_ray=1e6 * st["core_seconds"] / rays if rays else None)
            rows.append(row)
            log(f"  {label}: {row['wall_s']:.2f} s, rel. RMSE {100 * row['rel_rmse']:.2f}% "
                f"(noise subtracted {100 * row['rel_rmse_corr']:.2f}%), mean {100 * row['rel_mean_error']:+.2f}%, "
                f"speckles {row['speckles']}"
                + (f", core {row['core_us_per_ray']:.2f} us/ray" if row.get("core_us_per_ray") else ""))
    finally:
        worker.close()
    return rows, refs


# --- scenes -------------------------------------------------------------------------------------

def generated_scenes(out_dir, names, log):
    """The hard scenes, regenerated when bench/convergence_scenes.py or its helpers change."""
    d = out_dir / "scenes"
    stamp = hashlib.sha256(SCENES_SCRIPT.read_bytes() + (ROOT / "sample_blends" / "make_scenes.py").read_bytes())
    stamp = stamp.hexdigest()
    missing = [n for n in names if not (d / f"{n}.blend").exists()]
    if (d / "stamp").exists() and (d / "stamp").read_text() == stamp and not missing:
        return d
    log(f"generating {', '.join(names)} (bench/convergence_scenes.py)")
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    r = subprocess.run([sys.executable, str(SCENES_SCRIPT), "--out", str(d), *GENERATED_SCENES], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"generating the scenes failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    (d / "stamp").write_text(stamp)
    return d


def scene_list(names, out_dir, log):
    gen = [n for n in names if n in GENERATED_SCENES]
    gdir = generated_scenes(out_dir, gen, log) if gen else None
    out = []
    for n in names:
        if n in SAMPLE_SCENES:
            out.append(Scene(n, ROOT / "sample_blends" / f"{n}.blend", exact_point_truth=n in EXACT_POINT_TRUTH))
        elif n in GENERATED_SCENES:
            out.append(Scene(n, gdir / f"{n}.blend", generated=True, exact_point_truth=n in EXACT_POINT_TRUTH))
        elif n.endswith(".blend") and pathlib.Path(n).exists():
            out.append(Scene(pathlib.Path(n).stem, pathlib.Path(n).resolve()))
        else:
            raise SystemExit(f"unknown scene '{n}': one of {SAMPLE_SCENES + GENERATED_SCENES} or a .blend file")
    return out


# --- output -------------------------------------------------------------------------------------

CSV_FIELDS = ["scene", "config", "engine", "settings", "samples", "error_ratio", "truth", "status", "wall_s", "cpu_s",
              "load1", "rel_rmse", "rel_rmse_corr", "rel_rmse_corr_box", "rel_mean_error", "ref_noise", "resolve_floor",
              "speckles",
              "speckle_fraction", "converged_fraction", "point_lights", "shadow_rays", "shadow_rays_per_pixel",
              "core_s", "trace_s", "core_us_per_ray", "message"]


def write_csv(rows, path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


TIME_COLUMNS = {"wall": "wall_s", "cpu": "cpu_s"}


NUMERIC = {"samples", "wall_s", "cpu_s", "load1", "rel_rmse", "rel_rmse_corr", "rel_rmse_corr_box", "rel_mean_error",
           "ref_noise", "resolve_floor", "speckles", "speckle_fraction", "converged_fraction", "point_lights",
           "shadow_rays", "shadow_rays_per_pixel", "core_s", "trace_s", "core_us_per_ray"}


INTEGER = {"samples", "speckles", "point_lights", "shadow_rays"}


def read_csv(path):
    def value(k, v):
        if k not in NUMERIC:
            return v
        if v in ("", None):
            return None
        return int(float(v)) if k in INTEGER else float(v)
    with open(path) as f:
        return [{k: value(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def points(rows, scene, config, key="wall_s"):
    return [(r[key], r["rel_rmse_corr"], r["resolve_floor"]) for r in rows
            if r["scene"] == scene and r["config"] == config and r.get("status") == "ok"]


def run_label(r):
    s = json.loads(r["settings"])
    if r["engine"] == "CYCLES":
        return f"{s.get('samples')}"
    bits = [f"{s['error_ratio']:g}" if "error_ratio" in s else "",
            f"x{s['samples']}" if s.get("samples", 1) > 1 else ""]
    bits += [f"{k}={v}" for k, v in s.items() if k not in ("error_ratio", "samples", "integrator")]
    return " ".join(b for b in bits if b)


def default_rows_table(rows, scenes, key="wall_s"):
    """The scene-as-saved Lightcuts render of each scene against its truth, and Cycles at equal time."""
    head = ["scene", "point lights", "time", "rel. RMSE (raw)", "rel. RMSE (noise subtracted)", "mean error",
            "pixels > 3x Cycles", "core us/shadow ray", "Cycles at equal time"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in scenes:
        r = next((r for r in rows if r["scene"] == s and r["config"] == "default" and r.get("status") == "ok"), None)
        if r is None:
            continue
        cy = ana.error_at_time([p for n in CYCLES_NAMES for p in points(rows, s, n, key)], r[key])
        core = r.get("core_us_per_ray")
        lines.append("| " + " | ".join([
            s, f"{r.get('point_lights') or 0:,}", ana.fmt_seconds(r[key]), ana.fmt_error(r["rel_rmse"]),
            ana.fmt_error(r["rel_rmse_corr"]), f"{100 * r['rel_mean_error']:+.1f}%",
            f"{r['speckles']} ({100 * r['speckle_fraction']:.2f}%)", f"{core:.2f}" if core else "-",
            ana.fmt_error(cy) if cy is not None else "outside Cycles' runs"]) + " |")
    return "\n".join(lines)


def write_outputs(rows, scenes, opts, run_info):
    """CSV, charts, the Markdown tables and (with --readme) the README section, from the rows."""
    results = opts.results
    results.mkdir(parents=True, exist_ok=True)
    write_csv(rows, results / "convergence.csv")
    (results / "convergence.json").write_text(json.dumps(run_info, indent=1))
    charts = results / "convergence"
    charts.mkdir(exist_ok=True)
    names = [c.name for c in CONFIGS]
    lc_names = LIGHTCUTS_NAMES
    key = TIME_COLUMNS[opts.time]
    scene_points = {s: {n: points(rows, s, n, key) for n in names} for s in scenes}

    def ref_noise(s, truth):
        r = next((r for r in rows if r["scene"] == s and r.get("truth") == truth and r.get("status") == "ok"), None)
        return None if r is None else r["ref_noise"]

    def noise_cell(s, t):
        n = ref_noise(s, t)
        return "-" if n is None else "exact" if n == 0 else ana.fmt_error(n)
    noise = {s: ref_noise(s, "box") for s in scenes}
    noise_text = {s: " / ".join(noise_cell(s, t) for t in ("point", "box")) for s in scenes}
    panels = {}
    for s in scenes:
        series = {n: [(r[key], r["rel_rmse_corr"], run_label(r), r["resolve_floor"]) for r in rows
                      if r["scene"] == s and r["config"] == n and r.get("status") == "ok"] for n in names}
        ana.plot_scene(charts / f"{s}.png", s, series, noise.get(s))
        panels[s] = (series, noise.get(s))
    ana.plot_grid(results / "convergence.png", panels)
    failed = [r for r in rows if r.get("status") in ("crashed", "timeout", "error")]
    skipped = [r for r in rows if r.get("status") == "skipped"]
    md = [f"Measured {run_info['started']} on {run_info['machine']}; the whole run took "
          f"{run_info['elapsed'] / 60:.0f} min.",
          "",
          f"Command: `{run_info['command']}`" + ("" if opts.time == "wall" else
                                                 f"; tables rebuilt with `--from-csv ... --time {opts.time}`"),
          "",
          f"{'Wall' if opts.time == 'wall' else 'CPU (process, all threads)'} time to reach a relative RMSE "
          "(noise of the Cycles reference subtracted; *LC*: the best of "
          f"{', '.join(lc_names)}; *ratio*: Cycles' time over Lightcuts'; *ref. noise*: the box reference's own "
          "relative noise, point / box filter):",
          "",
          ana.markdown_target_table(scene_points, lc_names, CYCLES_NAMES, noise_text),
          "",
          "Lightcuts with the scene's own settings (the add-on's defaults where the scene sets none), against the "
          "truth of its pixel filter:",
          "",
          default_rows_table(rows, scenes, key),
          "",
          "Every engine configuration:",
          "",
          ana.markdown_engine_table(scene_points, names),
          ""]
    if failed:
        md += ["Failed runs:", ""] + [f"- {r['scene']} {r['config']} {r.get('settings', '')}: {r['message']}"
                                      for r in failed] + [""]
    if skipped:
        md += [f"{len(skipped)} runs skipped (predicted over the time cap, Cycles above half the reference's samples, "
               "or the run that is the truth itself); the CSV says which.", ""]
    text = "\n".join(md)
    (results / "convergence.md").write_text(text)
    if opts.readme and opts.quick:
        print("--quick: README not updated")
    elif opts.readme:
        a, b = "<!-- convergence:begin -->", "<!-- convergence:end -->"
        readme = pathlib.Path(opts.readme)
        t = readme.read_text()
        if a in t and b in t:
            readme.write_text(t[:t.index(a) + len(a)] + "\n" + text + "\n" + t[t.index(b):])
        else:
            print(f"{readme} has no {a} ... {b} markers: not updated")
    return text


def machine_text():
    cores = os.cpu_count()
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30
    model = ""
    try:
        model = next(x.split(":", 1)[1].strip() for x in open("/proc/cpuinfo") if x.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{cores} cores ({model}), {mem:.0f} GiB, CPU only, shared with other jobs "
            "(load average at each run in the CSV)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="smoke run: two scenes at 25%%, 64-sample references, "
                                                         "a few runs per engine; writes to out/convergence-quick")
    ap.add_argument("--scenes", help="comma-separated scene names or .blend paths (default: all)")
    ap.add_argument("--engines", help=f"comma-separated engine configurations (default: all of "
                                      f"{','.join(c.name for c in CONFIGS)})")
    ap.add_argument("--percent", type=int, default=None, help="resolution percentage (default: the scene's)")
    ap.add_argument("--reference-samples", type=int, default=None, help="samples of every Cycles reference")
    ap.add_argument("--time-cap", type=float, default=None, help="skip a run predicted to take longer (s)")
    ap.add_argument("--run-timeout", type=float, default=1800.0)
    ap.add_argument("--reference-timeout", type=float, default=3600.0)
    ap.add_argument("--cache", type=pathlib.Path, default=None, help="reference cache (default $LC_CACHE/convergence)")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="logs, generated scenes (default out/convergence)")
    ap.add_argument("--results", type=pathlib.Path, default=None, help="CSV, charts, table (default bench/results)")
    ap.add_argument("--readme", help="update the table in this README between the convergence markers")
    ap.add_argument("--keep-renders", action="store_true", help="keep every render as .npy under --out/renders")
    ap.add_argument("--from-csv", type=pathlib.Path, help="no renders: rebuild tables, charts (and README) from "
                                                          "this CSV (and the convergence.json next to it)")
    ap.add_argument("--time", choices=sorted(TIME_COLUMNS), default="wall",
                    help="the time of the tables and charts: wall (default) or the render process's CPU time")
    a = ap.parse_args(argv)
    if a.worker:
        return worker_main()
    a.command = "python bench/convergence.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if a.from_csv:
        a.results = (a.results or a.from_csv.parent).resolve()
        rows = read_csv(a.from_csv)
        info_path = a.from_csv.with_name("convergence.json")
        info = json.loads(info_path.read_text()) if info_path.exists() else \
            dict(started="?", machine=machine_text(), elapsed=float("nan"), command="?")
        print(write_outputs(rows, list(dict.fromkeys(r["scene"] for r in rows)), a, info))
        return
    a.out = (a.out or ROOT / "out" / ("convergence-quick" if a.quick else "convergence")).resolve()
    a.results = (a.results or (a.out / "results" if a.quick else RESULTS)).resolve()
    if a.quick:
        a.percent = a.percent or 25
        a.reference_samples = a.reference_samples or 64
        a.time_cap = a.time_cap or 20.0
    a.time_cap = a.time_cap or 120.0
    cache = (a.cache or pathlib.Path(os.environ.get("LC_CACHE", "/var/cache/lightcuts")) / "convergence").resolve()
    cache.mkdir(parents=True, exist_ok=True)
    names = a.scenes.split(",") if a.scenes else (QUICK_SCENES if a.quick else SAMPLE_SCENES + GENERATED_SCENES)
    configs = CONFIGS
    if a.engines:
        wanted = a.engines.split(",")
        unknown = set(wanted) - {c.name for c in CONFIGS}
        if unknown:
            ap.error(f"unknown engine configurations {sorted(unknown)}")
        configs = [c for c in CONFIGS if c.name in wanted]
    a.out.mkdir(parents=True, exist_ok=True)
    a.user_dir = pathlib.Path(tempfile.mkdtemp(prefix="lc-convergence-user-"))
    t0 = time.time()
    started = time.strftime("%Y-%m-%d %H:%M")

    def log(msg):
        print(f"[{time.time() - t0:7.0f} s] {msg}", flush=True)

    scenes = scene_list(names, a.out, log)
    rows = []
    try:
        for sc in scenes:
            log(f"{sc.name} ({sc.path})")
            r, _ = run_scene(sc, configs, a, cache, log)
            rows += r
            write_csv(rows, a.out / "convergence-partial.csv")
    finally:
        shutil.rmtree(a.user_dir, ignore_errors=True)
    info = dict(started=started, machine=machine_text(), elapsed=time.time() - t0, command=a.command)
    text = write_outputs(rows, [s.name for s in scenes], a, info)
    print(text)
    log(f"wrote {a.results / 'convergence.csv'}, {a.results / 'convergence.md'}, charts in {a.results / 'convergence'}")


if __name__ == "__main__":
    main()
