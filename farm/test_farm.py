"""End-to-end render-farm test (`make test-farm`): a Flamenco Manager and Workers on this machine
render Lightcuts jobs, and every image is checked against a single-machine render.

What it does (README "Render farms"):

1. Set-up, cached under LC_CACHE: flamenco-manager and flamenco-worker built from the shared source
   (farm/build_flamenco.sh, run by make), Debian trixie's Blender 4.3 in a chroot (`make blender-cli`),
   and for each Worker and for the local renders a Blender user directory with the extension
   installed as a farm admin does: `blender --command extension install-file -r user_default -e ZIP`
   (skipped while the zip is the same). The scenes (farm/farm_scenes.py, saved by that Blender) go to
   a local folder that is the Manager's shared storage.
2. The Manager on 127.0.0.1 (a free port), the job type farm/flamenco/scripts/lightcuts-tiles.js in
   its scripts/ folder, two Workers (worker-a, worker-b; own processes, names, folders). Jobs go
   through the REST API:
   - frames: `simple-blender-render`, animated scene, frames 1-6, chunk 1, multilayer EXR; with both
     Workers and again with one;
   - tiles: `lightcuts-tiles`, a RECONSTRUCTION still as 2x2 border tiles and a merge task;
   - failing frames: a scene without camera and one with a panoramic camera: the task fails with
     Blender's / the engine's message in its log and no image is written;
   - threads: a third Worker whose Blender runs with `-t 1`; the engine's stats (`Lightcuts stats:`
     in the task log) must say one thread.
3. Single-machine references with `blender -b` (same binary, after the farm jobs so that nothing else
   runs beside them); every farm frame must have the LC passes and be bit-identical (every channel's
   pixel array) to its reference, the merged still too.
4. Fault: worker-a is SIGKILLed (its process group) in the middle of a render; the Manager re-queues
   the task once the Worker times out (worker_timeout 30 s; the Manager checks every 60 s, the first
   time 5 min after it started: constants of Flamenco 3.9, so the test waits for that) and the job
   completes with correct frames. The time from the kill to the re-queue is measured.
5. out/farm/report.md and report.json. Every process is stopped at the end by its process group,
   also when a step fails (try/finally, atexit, SIGTERM/SIGHUP handlers).

Workers are woken just after a job is submitted and put to sleep when it is done: an idle awake
Flamenco Worker asks for work only every 20 s, a sleeping one checks its status every 3 s.

usage: .venv/bin/python farm/test_farm.py [--cache LC_CACHE] [--out out/farm]
"""
import argparse
import atexit
import hashlib
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
FARM = ROOT / "farm"
sys.path.insert(0, str(ROOT / "tools"))
from exr_io import read_exr  # noqa: E402

BLENDER_CLI = ROOT / "tools" / "blender_cli.sh"
WORKER_BLENDER = FARM / "blender-worker.sh"
JOB_SCRIPTS = FARM / "flamenco" / "scripts"
MERGE_SCRIPT = FARM / "flamenco" / "merge_tiles.py"
#: Passes every Lightcuts frame must have (the engine's own and Combined).
LC_PASSES = ("Combined", "LC Direct", "LC Environment", "LC Indirect", "LC Shadow Rays", "LC Lights", "LC Cut Size")
FRAMES = "1-6"
FAULT_FRAMES = "1-4"
THREAD_FRAMES = "1-2"
WORKER_TIMEOUT_S = 30  # > the 20 s an idle Worker waits between requests for work
TIMEOUT_CHECK_START_S = 300  # Flamenco 3.9 internal/manager/timeout_checker: timeoutInitialSleep
FINAL = {"completed", "failed", "canceled"}
STATS = re.compile(r"Lightcuts stats: (\{.*\})\s*$", re.M)


def log(msg):
    print(f"[farm {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def frame_list(spec):
    a, b = map(int, spec.split("-"))
    return list(range(a, b + 1))


# --- processes: everything started here is in its own process group, stopped by that group ----

class Processes:
    def __init__(self):
        self.procs = {}  # name -> Popen

    def start(self, name, cmd, cwd, env, logfile):
        out = open(logfile, "ab")
        p = subprocess.Popen([str(c) for c in cmd], cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        out.close()
        self.procs[name] = p
        log(f"started {name} (pid {p.pid}, process group {p.pid})")
        return p

    def kill_group(self, name, sig=signal.SIGKILL):
        p = self.procs[name]
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, name, grace=15.0):
        """SIGTERM to the group (a Worker signs off, the Manager shuts down), then SIGKILL."""
        p = self.procs.pop(name, None)
        if p is None:
            return
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                p.wait(grace)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(p.pid, signal.SIGKILL)  # whatever is left of the group (a Blender mid-render)
        except ProcessLookupError:
            pass
        p.wait()
        log(f"stopped {name} (pid {p.pid}, exit {p.returncode})")

    def stop_all(self):
        # Workers first (they sign off at the Manager), the Manager last.
        for name in sorted(self.procs, key=lambda n: n == "manager"):
            self.stop(name)


def group_pids(pgid):
    pids = []
    for d in pathlib.Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if os.getpgid(int(d.name)) == pgid:
                    pids.append(int(d.name))
            except (ProcessLookupError, PermissionError):
                pass
    return pids


def blender_in_group(pgid, needle):
    """(pid, seconds running) of a `blender` process of the group whose command line holds `needle`."""
    tick = os.sysconf("SC_CLK_TCK")
    uptime = float(pathlib.Path("/proc/uptime").read_text().split()[0])
    for pid in group_pids(pgid):
        try:
            comm = pathlib.Path(f"/proc/{pid}/comm").read_text().strip()
            cmdline = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            start = int(pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
        except (FileNotFoundError, ProcessLookupError):
            continue
        if comm == "blender" and needle in cmdline:
            return pid, uptime - start / tick
    return None


# --- Blender (the chroot's, as the Workers run it) ---------------------------------------------

def blender(args, user, logfile, env_extra=None, check=True):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user), **(env_extra or {}))
    t0 = time.perf_counter()
    p = subprocess.run([str(BLENDER_CLI), "run", *map(str, args)], capture_output=True, text=True, env=env)
    with open(logfile, "a") as f:
        f.write(f"$ blender {' '.join(map(str, args))}\n{p.stdout}\n{p.stderr}\n[exit {p.returncode}, "
                f"{time.perf_counter() - t0:.1f} s]\n")
    if check and p.returncode != 0:
        raise RuntimeError(f"blender {' '.join(map(str, args[:4]))} ... failed (exit {p.returncode}), see {logfile}")
    return p


def install_extension(user, zip_path, logfile):
    """The extension in a Blender user directory, as a farm admin installs it (skipped when done)."""
    digest = hashlib.sha256(zip_path.read_bytes()).hexdigest()
    stamp = user / ".lightcuts-installed"
    if stamp.exists() and stamp.read_text() == digest:
        return False
    shutil.rmtree(user, ignore_errors=True)
    user.mkdir(parents=True)
    blender(["--command", "extension", "install-file", "-r", "user_default", "-e", zip_path], user, logfile)
    stamp.write_text(digest)
    return True


# --- images ----------------------------------------------------------------------------------

def compare(a_path, b_path):
    """Every pass of two multilayer EXRs: same passes, same shapes, bit-identical float32 values."""
    a, b = read_exr(a_path), read_exr(b_path)
    if set(a) != set(b):
        return dict(identical=False, why=f"passes differ: {sorted(set(a) ^ set(b))}", passes=sorted(a))
    diffs = {}
    for name in a:
        x, y = a[name].astype(np.float32), b[name].astype(np.float32)
        if x.shape != y.shape:
            diffs[name] = f"shape {x.shape} vs {y.shape}"
        elif not np.array_equal(x.view(np.uint32), y.view(np.uint32)):
            n = int(np.any(x != y, axis=-1).sum())
            diffs[name] = f"{n} pixels differ, max |d| {float(np.nanmax(np.abs(x - y))):.3g}"
    missing = [p for p in LC_PASSES if p not in a]
    return dict(identical=not diffs and not missing, passes=sorted(a), missing_passes=missing, diffs=diffs,
                shape=list(a["Combined"].shape[:2]))


# --- the Manager's REST API ------------------------------------------------------------------

class Manager:
    def __init__(self, url):
        self.url = url.rstrip("/")

    def call(self, method, path, body=None, raw=False):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"} if data else {})
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                text = r.read().decode()
        except urllib.error.HTTPError as e:
            raise RuntimeError(f"{method} {path}: HTTP {e.code}: {e.read().decode()[:2000]}") from None
        if raw:
            return text
        return json.loads(text) if text.strip() else None

    def get(self, path, **kw):
        return self.call("GET", path, **kw)

    def post(self, path, body):
        return self.call("POST", path, body)

    def workers(self):
        return {w["name"]: w for w in self.get("/api/v3/worker-mgt/workers")["workers"]}

    def set_worker(self, name, status):
        # Always sent: asking for the current status cancels a change still pending (a Worker
        # told to sleep after the last job that has not yet asked the Manager again).
        w = self.workers()[name]
        self.post(f"/api/v3/worker-mgt/workers/{w['id']}/setstatus", {"status": status, "is_lazy": False})

    def wait_workers(self, want, timeout=120):
        """Wait until every named Worker has the wanted status ({name: status})."""
        t_end = time.monotonic() + timeout
        while True:
            ws = self.workers()
            if all(n in ws and ws[n]["status"] == s for n, s in want.items()):
                return ws
            if time.monotonic() > t_end:
                raise RuntimeError(f"workers did not reach {want}: "
                                   f"{ {n: w['status'] for n, w in ws.items()} }")
            time.sleep(0.5)

    def task_log(self, task_id):
        info = self.get(f"/api/v3/tasks/{task_id}/log")
        if not info:
            return ""
        return self.get("/" + info["url"].lstrip("/"), raw=True)


class JobRun:
    """One job: submitted, Workers woken, watched (task states with the driver's clock) until done."""

    def __init__(self, mgr, body, wake, expect="completed", timeout=900, on_poll=None, dead=None):
        self.mgr, self.name, self.expect = mgr, body["name"], expect
        self.t_submit = time.monotonic()
        job = mgr.post("/api/v3/jobs", body)
        self.id = job["id"]
        for w in wake:
            mgr.set_worker(w, "awake")
        self.tasks = {}  # id -> dict(name, status, first_active, done, worker, history)
        t_end = self.t_submit + timeout
        while True:
            now = time.monotonic()
            for t in mgr.get(f"/api/v3/jobs/{self.id}/tasks")["tasks"]:
                rec = self.tasks.setdefault(t["id"], dict(name=t["name"], status=None, history=[], workers=[]))
                if t["status"] != rec["status"]:
                    rec["history"].append((round(now - self.t_submit, 2), t["status"]))
                    rec["status"] = t["status"]
                    if t["status"] == "active" and "first_active" not in rec:
                        rec["first_active"] = now
                    if t["status"] in FINAL:
                        rec["done"] = now
                wname = (t.get("worker") or {}).get("name")
                if wname and (not rec["workers"] or rec["workers"][-1] != wname):
                    rec["workers"].append(wname)
            if on_poll:
                on_poll(self, now)
            self.status = mgr.get(f"/api/v3/jobs/{self.id}")["status"]
            if self.status in FINAL and all(r["status"] in FINAL | {"queued", "soft-failed"} or r["status"] is None
                                            for r in self.tasks.values()):
                break
            if now > t_end:
                raise RuntimeError(f"job {self.name} not done after {timeout} s (status {self.status}, tasks "
                                   f"{ {r['name']: r['status'] for r in self.tasks.values()} })")
            time.sleep(0.25)
        self.t_done = time.monotonic()
        self.wall = self.t_done - self.t_submit
        starts = [r["first_active"] for r in self.tasks.values() if "first_active" in r]
        self.render_span = self.t_done - min(starts) if starts else 0.0
        # Back to sleep before the next job, so that every job starts from sleeping Workers.
        alive = [w for w in wake if w not in (dead or ())]
        for w in alive:
            mgr.set_worker(w, "asleep")
        mgr.wait_workers({w: "asleep" for w in alive})
        for tid, rec in self.tasks.items():
            rec["log"] = mgr.task_log(tid)
        if self.status != expect:
            raise RuntimeError(f"job {self.name}: status {self.status}, expected {expect}; tasks "
                               f"{ {r['name']: (r['status'], r['workers']) for r in self.tasks.values()} }")
        log(f"job {self.name}: {self.status} in {self.wall:.1f} s ({len(self.tasks)} tasks, from the first task "
            f"started {self.render_span:.1f} s)")

    def summary(self):
        return dict(name=self.name, id=self.id, status=self.status, wall_seconds=round(self.wall, 2),
                    first_task_to_done_seconds=round(self.render_span, 2),
                    tasks=[dict(name=r["name"], status=r["status"], workers=r["workers"], history=r["history"],
                                seconds=round(r["done"] - r["first_active"], 2) if "done" in r and "first_active" in r
                                else None)
                           for r in sorted(self.tasks.values(), key=lambda r: r["name"])])


def render_job(name, blend, scene, frames, out_dir):
    return dict(name=name, type="simple-blender-render", priority=50, submitter_platform="linux", settings=dict(
        frames=frames, chunk_size=1, render_output_root=str(out_dir.parent), add_path_components=0,
        render_output_path=str(out_dir / "frame_######"), blendfile=str(blend), fps=24.0,
        format="OPEN_EXR_MULTILAYER", image_file_extension=".exr", has_previews=False, scene=scene))


# --- the test --------------------------------------------------------------------------------

class Farm:
    def __init__(self, a):
        self.a = a
        self.cache = a.cache.resolve()
        self.out = a.out.resolve()
        self.run_dir = self.out / "run"
        self.shared = self.run_dir / "shared"
        self.bin = self.cache / "flamenco" / "bin"
        self.users = self.cache / "farm" / "blender-users"
        self.procs = Processes()
        self.verify = []  # image checks of finished jobs, run once the local references exist
        self.results = dict(checks=[], jobs={})
        self.failures = []
        self.setup_log = self.out / "setup.log"

    def check(self, what, ok, detail=""):
        self.results["checks"].append(dict(what=what, ok=bool(ok), detail=detail))
        log(f"{'ok  ' if ok else 'FAIL'} {what}{': ' + detail if detail else ''}")
        if not ok:
            self.failures.append(f"{what}: {detail}")

    # -- set-up --
    def setup(self):
        for exe in ("flamenco-manager", "flamenco-worker"):
            if not (self.bin / exe).exists():
                raise SystemExit(f"{self.bin / exe} missing: run farm/build_flamenco.sh (make test-farm does)")
        if not (self.cache / "trixie-root" / ".lightcuts-ready").exists():
            raise SystemExit("the trixie chroot is missing: run `make blender-cli` (make test-farm does)")
        zips = sorted((ROOT / "dist").glob("lightcuts-*.zip"), key=lambda p: p.stat().st_mtime)
        if not zips:
            raise SystemExit("no extension zip in dist/: run `make extension`")
        self.zip = zips[-1]
        shutil.rmtree(self.run_dir, ignore_errors=True)
        for d in (self.shared / "scenes", self.shared / "renders", self.out / "local"):
            shutil.rmtree(d, ignore_errors=True)
            d.mkdir(parents=True)
        t0 = time.perf_counter()
        fresh = [n for n in ("local", "worker-a", "worker-b", "worker-t1")
                 if install_extension(self.users / n, self.zip, self.setup_log)]
        self.results["install"] = dict(zip=self.zip.name, fresh=fresh, seconds=round(time.perf_counter() - t0, 1),
                                       command="blender --command extension install-file -r user_default -e "
                                               + self.zip.name)
        log(f"extension {self.zip.name} installed for {fresh or 'nobody (cached)'}")
        # The merge script on the shared storage, as the Workers see it.
        self.merge_script = self.shared / "lightcuts" / MERGE_SCRIPT.name
        self.merge_script.parent.mkdir(parents=True)
        shutil.copy2(MERGE_SCRIPT, self.merge_script)
        p = blender(["-b", "--python", FARM / "farm_scenes.py", "--", "--out", self.shared / "scenes"],
                    self.users / "local", self.setup_log)
        self.scenes = json.loads(re.search(r"^FARM_SCENES (.*)$", p.stdout, re.M).group(1))
        v = blender(["--version"], self.users / "local", self.setup_log).stdout.splitlines()[0]
        self.results["blender"] = v
        log(f"scenes saved by {v}")

    def local_renders(self):
        """Single-machine references: `blender -b FILE -o ... -F OPEN_EXR_MULTILAYER` (same binary)."""
        ref = self.out / "local"
        t0 = time.perf_counter()
        self.ref = {}
        self.results["local"] = {}
        for key, frames in (("animated", FRAMES), ("heavy", FAULT_FRAMES), ("still", "1-1")):
            a, b = frames.split("-")
            t1 = time.perf_counter()
            blender(["-b", self.scenes[key]["path"], "-o", ref / f"{key}_######", "-F", "OPEN_EXR_MULTILAYER",
                     "-s", a, "-e", b, "-a"], self.users / "local", self.setup_log)
            self.results["local"][key] = dict(frames=frames, seconds=round(time.perf_counter() - t1, 1))
            for f in frame_list(frames):
                self.ref[(key, f)] = ref / f"{key}_{f:06d}.exr"
                if not self.ref[(key, f)].exists():
                    raise RuntimeError(f"local render {self.ref[(key, f)]} missing, see {self.setup_log}")
        self.results["local_seconds"] = round(time.perf_counter() - t0, 1)
        log(f"local references rendered in {self.results['local_seconds']} s")

    # -- the farm --
    def start_manager(self):
        mdir = self.run_dir / "manager"
        (mdir / "scripts").mkdir(parents=True)
        # The executable beside its scripts/ folder (Flamenco looks for job types next to itself).
        try:
            os.link(self.bin / "flamenco-manager", mdir / "flamenco-manager")
        except OSError:
            shutil.copy2(self.bin / "flamenco-manager", mdir / "flamenco-manager")
        for js in JOB_SCRIPTS.glob("*.js"):
            shutil.copy2(js, mdir / "scripts" / js.name)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        cfg = f"""# Written by farm/test_farm.py.
_meta:
  version: 3
manager_name: Lightcuts test farm
database: flamenco-manager.sqlite
listen: 127.0.0.1:{self.port}
autodiscoverable: false
local_manager_storage_path: ./flamenco-manager-storage
shared_storage_path: {self.shared}
shaman:
  enabled: false
task_timeout: 10m0s
worker_timeout: {WORKER_TIMEOUT_S}s
blocklist_threshold: 3
task_fail_after_softfail_count: 3
variables:
  blender:
    values:
      - platform: linux
        value: {WORKER_BLENDER}
  blenderArgs:
    values:
      - platform: all
        value: -b -y
  lightcuts_merge:
    values:
      - platform: linux
        value: {self.merge_script}
"""
        (mdir / "flamenco-manager.yaml").write_text(cfg)
        self.manager_log = mdir / "manager.log"
        self.procs.start("manager", [mdir / "flamenco-manager"], mdir, dict(os.environ), self.manager_log)
        self.t_manager = time.monotonic()
        self.mgr = Manager(f"http://127.0.0.1:{self.port}")
        t_end = time.monotonic() + 60
        while True:
            try:
                ver = self.mgr.get("/api/v3/version")
                break
            except (urllib.error.URLError, ConnectionError, RuntimeError):
                if self.procs.procs["manager"].poll() is not None or time.monotonic() > t_end:
                    raise RuntimeError(f"the Manager did not start, see {self.manager_log}") from None
                time.sleep(0.3)
        self.results["manager"] = dict(version=ver.get("version"), port=self.port, shared_storage=str(self.shared),
                                       config=cfg)
        types = [t["name"] for t in self.mgr.get("/api/v3/jobs/types")["job_types"]]
        self.check("the Manager offers the lightcuts-tiles job type from its scripts/ folder",
                   "lightcuts-tiles" in types, f"job types {types}")
        log(f"Manager {ver.get('version')} on port {self.port}")

    def start_worker(self, name, threads=None):
        wdir = self.run_dir / name
        (wdir / "home").mkdir(parents=True)
        (wdir / "flamenco-worker.yaml").write_text(
            f"# Written by farm/test_farm.py.\nmanager_url: http://127.0.0.1:{self.port}/\nworker_name: {name}\n"
            "task_types: [blender, file-management, misc]\n")
        env = dict(os.environ, FLAMENCO_HOME=str(wdir / "home"), BLENDER_USER_RESOURCES=str(self.users / name),
                   LC_CACHE=str(self.cache))
        env.pop("LC_BLENDER_THREADS", None)
        if threads:
            env["LC_BLENDER_THREADS"] = str(threads)
        return self.procs.start(name, [self.bin / "flamenco-worker"], wdir, env, wdir / "worker.log")

    def check_frames(self, job, key, frames, out_dir, label):
        rows = []
        for f in frame_list(frames):
            path = out_dir / f"frame_{f:06d}.exr"
            if not path.exists():
                rows.append(dict(frame=f, identical=False, why="missing"))
                continue
            rows.append(dict(frame=f, **compare(path, self.ref[(key, f)])))
        bad = [r for r in rows if not r["identical"]]
        self.check(f"{label}: every frame exists, has the LC passes and is bit-identical to `blender -b`",
                   not bad, f"{len(rows) - len(bad)}/{len(rows)} identical" + (f"; {bad}" if bad else ""))
        return rows

    def frames_job(self, label, workers):
        out_dir = self.shared / "renders" / label
        sc = self.scenes["animated"]
        job = JobRun(self.mgr, render_job(label, sc["path"], sc["scene"], FRAMES, out_dir), wake=workers)
        s = job.summary()
        self.verify.append(lambda: s.update(frames=self.check_frames(job, "animated", FRAMES, out_dir, label)))
        s["workers_awake"] = workers
        s["tasks_per_worker"] = {w: sum(1 for t in s["tasks"] if t["workers"][-1:] == [w]) for w in workers}
        self.results["jobs"][label] = s
        return job

    def tiles_job(self):
        sc = self.scenes["still"]
        out_dir = self.shared / "renders" / "tiles"
        body = dict(name="tiles", type="lightcuts-tiles", priority=50, submitter_platform="linux", settings=dict(
            frame=1, tiles_x=2, tiles_y=2, tile_size=sc["tile_size"], samples=sc["samples"],
            resolution_x=sc["resolution"][0],
            resolution_y=sc["resolution"][1], render_output_path=str(out_dir / "still"), blendfile=sc["path"],
            scene=sc["scene"]))
        job = JobRun(self.mgr, body, wake=["worker-a", "worker-b"])
        s = job.summary()
        merged = out_dir / "still_000001.exr"
        tiles = sorted((out_dir / "tiles").glob("*.exr"))
        s["tile_files"] = [t.name for t in tiles]
        s["tile_sizes"] = {t.name: list(read_exr(t)["Combined"].shape[:2][::-1]) for t in tiles}
        self.check("tiles: one task per tile and a merge task",
                   len(job.tasks) == 5 and sum(r["name"] == "merge" for r in job.tasks.values()) == 1,
                   f"tasks {[r['name'] for r in job.tasks.values()]}")

        def verify():
            if merged.exists():
                s["merged"] = compare(merged, self.ref[("still", 1)])
                self.check("tiles: the merged EXR is bit-identical to the single-machine render",
                           s["merged"]["identical"],
                           json.dumps({k: s["merged"].get(k) for k in ("diffs", "missing_passes", "shape")}))
            else:
                self.check("tiles: the merged EXR exists", False, str(merged))
        self.verify.append(verify)
        self.results["jobs"]["tiles"] = s

    def failing_jobs(self):
        # Blender refuses a scene without camera itself; the engine refuses a panoramic camera.
        expect = {"nocam": r"Error: Cannot render, no camera",
                  "pano": r"Error: Lightcuts: the active camera .*must be a Perspective or Orthographic camera"}
        for key, message in expect.items():
            sc = self.scenes[key]
            out_dir = self.shared / "renders" / f"failing-{key}"
            job = JobRun(self.mgr, render_job(f"failing-{key}", sc["path"], sc["scene"], "3-3", out_dir),
                         wake=["worker-a", "worker-b"], expect="failed")
            s = job.summary()
            (rec,) = job.tasks.values()
            text = rec["log"]
            s["log_excerpt"] = [ln for ln in text.splitlines()
                                if re.search(r"Error:|exited abnormally|Saved:|Task failed|failed by", ln)][:12]
            s["saved_lines"] = len(re.findall(r"Saved: '", text))
            s["exit_codes"] = sorted(set(re.findall(r"exited abnormally with code (-?\d+)", text)))
            s["attempts"] = len(rec["workers"])
            s["files_written"] = sorted(p.name for p in out_dir.glob("*")) if out_dir.exists() else []
            found = re.search(message, text)
            s["message"] = found.group(0) if found else None
            self.check(f"failing frame ({key}): the task fails with the message in its log",
                       rec["status"] == "failed" and found is not None,
                       f"{s['message']!r}; task {rec['status']} after {s['attempts']} attempts on "
                       f"{rec['workers']}; exit codes {s['exit_codes']}")
            self.check(f"failing frame ({key}): no image written, no Saved: line",
                       not s["files_written"] and s["saved_lines"] == 0, f"files {s['files_written']}")
            self.results["jobs"][f"failing-{key}"] = s

    def threads_job(self):
        self.start_worker("worker-t1", threads=1)
        self.mgr.wait_workers({"worker-t1": "awake"})
        self.mgr.set_worker("worker-t1", "asleep")
        self.mgr.wait_workers({"worker-t1": "asleep"})
        sc = self.scenes["animated"]
        out_dir = self.shared / "renders" / "threads"
        job = JobRun(self.mgr, render_job("threads", sc["path"], sc["scene"], THREAD_FRAMES, out_dir),
                     wake=["worker-t1"])
        s = job.summary()
        self.verify.append(lambda: s.update(frames=self.check_frames(job, "animated", THREAD_FRAMES, out_dir,
                                                                     "threads (-t 1)")))
        stats = [json.loads(m) for r in job.tasks.values() for m in STATS.findall(r["log"])]
        s["stats_threads"] = [st.get("threads") for st in stats]
        self.check("threads: every task ran on worker-t1",
                   all(r["workers"] == ["worker-t1"] for r in job.tasks.values()),
                   str([r["workers"] for r in job.tasks.values()]))
        self.check("threads: the engine's stats of the -t 1 Worker say 1 thread",
                   len(stats) == len(job.tasks) and all(st.get("threads") == 1 for st in stats),
                   f"stats 'threads' per task: {s['stats_threads']}"
                   + ("" if all("threads" in st for st in stats) else " (the engine's stats have no 'threads')"))
        # The other Workers' renders (the frames job's task logs): Blender's Auto, every core.
        other = [json.loads(m).get("threads") for r in self.results["jobs"]["frames-2-workers"]["logs"]
                 for m in STATS.findall(r)]
        s["other_workers_threads"] = other
        self.check("threads: the Workers without -t used every core (Blender's Auto threads)",
                   len(other) == len(frame_list(FRAMES)) and all(t == os.cpu_count() for t in other),
                   f"stats 'threads' per task: {other}, {os.cpu_count()} cores")
        self.results["jobs"]["threads"] = s
        self.procs.stop("worker-t1")

    def fault_job(self):
        """SIGKILL worker-a's process group in the middle of a render; the Manager must re-queue the task."""
        sc = self.scenes["heavy"]
        out_dir = self.shared / "renders" / "fault"
        state = dict(killed=None)
        pgid = self.procs.procs["worker-a"].pid
        dead = set()  # Workers killed here: not put back to sleep after the job

        def on_poll(job, now):
            if state["killed"] is None:
                hit = blender_in_group(pgid, sc["path"])
                if hit and hit[1] >= 2.0:  # Blender started and past its start-up: rendering
                    active = [r for r in job.tasks.values()
                              if r["status"] == "active" and r["workers"][-1:] == ["worker-a"]]
                    if active:
                        frames_before = sorted(p.name for p in out_dir.glob("*.exr"))
                        self.procs.kill_group("worker-a")
                        dead.add("worker-a")
                        state.update(killed=now, task=active[0]["name"], blender_pid=hit[0],
                                     blender_seconds=round(hit[1], 2), frames_before=frames_before,
                                     manager_uptime=round(now - self.t_manager, 1))
                        log(f"SIGKILL process group {pgid} (worker-a) while its Blender (pid {hit[0]}) "
                            f"rendered {active[0]['name']} for {hit[1]:.1f} s")
            elif "requeued" not in state:
                rec = next(r for r in job.tasks.values() if r["name"] == state["task"])
                if rec["status"] != "active":
                    state.update(requeued=now, requeue_seconds=round(now - state["killed"], 1),
                                 requeue_status=rec["status"], requeue_manager_uptime=round(now - self.t_manager, 1))
                    log(f"task {state['task']} {rec['status']} {now - state['killed']:.1f} s after the kill")

        job = JobRun(self.mgr, render_job("fault", sc["path"], sc["scene"], FAULT_FRAMES, out_dir),
                     wake=["worker-a", "worker-b"], on_poll=on_poll, timeout=900, dead=dead)
        s = job.summary()
        s["kill"] = {k: v for k, v in state.items() if k not in ("killed", "requeued")}
        self.check("fault: worker-a was killed in the middle of a render", state["killed"] is not None,
                   json.dumps(s["kill"]))
        if state["killed"] is not None:
            rec = next(r for r in job.tasks.values() if r["name"] == state["task"])
            self.check("fault: the Manager re-queued the killed Worker's task and another Worker completed it",
                       "requeued" in state and rec["status"] == "completed" and rec["workers"][-1] != "worker-a",
                       f"{state.get('requeue_seconds')} s after the kill (Manager up "
                       f"{state.get('manager_uptime')} s at the kill); task workers {rec['workers']}, "
                       f"history {rec['history']}")
            self.check("fault: worker-a is no longer awake at the Manager",
                       self.mgr.workers()["worker-a"]["status"] != "awake", self.mgr.workers()["worker-a"]["status"])
        s["frames"] = self.check_frames(job, "heavy", FAULT_FRAMES, out_dir, "fault")
        self.results["jobs"]["fault"] = s

    def run(self):
        t0 = time.perf_counter()
        self.setup()
        self.start_manager()
        for w in ("worker-a", "worker-b"):
            self.start_worker(w)
        self.mgr.wait_workers({"worker-a": "awake", "worker-b": "awake"})
        for w in ("worker-a", "worker-b"):
            self.mgr.set_worker(w, "asleep")
        self.mgr.wait_workers({"worker-a": "asleep", "worker-b": "asleep"})
        log("two Workers signed on and asleep until a job comes")
        job = self.frames_job("frames-2-workers", ["worker-a", "worker-b"])
        self.results["jobs"]["frames-2-workers"]["logs"] = [r["log"] for r in job.tasks.values()]
        self.frames_job("frames-1-worker", ["worker-a"])
        self.tiles_job()
        self.failing_jobs()
        self.threads_job()
        # The single-machine references, then the image checks of the jobs so far (no render of
        # the driver's runs beside the farm's, so the job times are the farm's own).
        self.local_renders()
        for v in self.verify:
            v()
        # Flamenco's timeout checker runs first 5 min after the Manager started, then every 60 s:
        # kill the Worker after that, so that the re-queue time is that of a farm that is up.
        wait = TIMEOUT_CHECK_START_S + 5 - (time.monotonic() - self.t_manager)
        if wait > 0:
            log(f"waiting {wait:.0f} s for the Manager's timeout checker to start (5 min after the Manager)")
            time.sleep(wait)
        self.fault_job()
        self.results["seconds"] = round(time.perf_counter() - t0, 1)

    def report(self):
        r = self.results
        r["failures"] = self.failures
        r["jobs"].get("frames-2-workers", {}).pop("logs", None)
        (self.out / "report.json").write_text(json.dumps(r, indent=2, default=str))
        write_report(self.out / "report.md", r)
        log(f"report: {self.out / 'report.md'}")


def write_report(path, r):
    J = r["jobs"]
    L = ["# Render farm test (`make test-farm`)", "",
         f"Flamenco Manager {r.get('manager', {}).get('version', '?')} and Workers on one machine "
         f"({os.cpu_count()} cores), Workers' Blender: {r.get('blender', '?')} (Debian trixie chroot) with "
         f"`{r.get('install', {}).get('command', '')}`; local references with `blender -b` (same binary). "
         f"Total {r.get('seconds', 0):.0f} s. Bit-identical = every channel of every pass equal as float32 bits.", ""]
    L += ["| job | type | tasks | Workers | wall s (submit to done) | first task start to done s | "
          "mean task s (active to done) | images |", "|---|---|---|---|---|---|---|---|"]
    sbr = "simple-blender-render"
    kinds = {"frames-2-workers": f"{sbr}, frames 1-6", "frames-1-worker": f"{sbr}, frames 1-6",
             "tiles": "lightcuts-tiles, 2x2 + merge", "failing-nocam": f"{sbr}, frame 3, no camera",
             "failing-pano": f"{sbr}, frame 3, panoramic camera", "threads": f"{sbr}, frames 1-2",
             "fault": f"{sbr}, frames 1-4, 288x192 49 spp"}
    for name, s in J.items():
        workers = sorted({w for t in s.get("tasks", []) for w in t["workers"]})
        if "frames" in s:
            ok = sum(f["identical"] for f in s["frames"])
            img = f"{ok}/{len(s['frames'])} bit-identical"
        elif "merged" in s:
            img = "merged: " + ("bit-identical" if s["merged"]["identical"] else "DIFFERS")
        elif name.startswith("failing"):
            img = f"none written ({len(s.get('files_written', []))} files)"
        else:
            img = ""
        secs = [t["seconds"] for t in s.get("tasks", []) if t.get("seconds") is not None]
        mean = f"{sum(secs) / len(secs):.1f}" if secs else ""
        L.append(f"| {name} | {kinds.get(name, '')} | {len(s.get('tasks', []))} | {', '.join(workers)} | "
                 f"{s.get('wall_seconds', 0):.1f} | {s.get('first_task_to_done_seconds', 0):.1f} | {mean} | {img} |")
    loc = r.get("local") or {}
    if loc:
        L += ["", "Single-machine references (`blender -b FILE -o ... -F OPEN_EXR_MULTILAYER -s A -e B -a`, one "
              "Blender each): " + ", ".join(f"{k} frames {v['frames']} {v['seconds']} s" for k, v in loc.items())
              + ". Times on the farm include Blender's start-up per task and the Workers' pauses between tasks."]
    L += ["", "Checks:", ""]
    L += [f"- {'ok' if c['ok'] else '**FAILED**'}: {c['what']}" + (f" ({c['detail']})" if c["detail"] else "")
          for c in r["checks"]]
    if "tiles" in J:
        t = J["tiles"]
        L += ["", "## Tiles", "", "Tile files and their sizes (W x H): " +
              ", ".join(f"{k} {v[0]}x{v[1]}" for k, v in t.get("tile_sizes", {}).items()) + "."]
        L += ["", "| task | worker | s |", "|---|---|---|"] + [
            f"| {x['name']} | {', '.join(x['workers'])} | {x['seconds']} |" for x in t["tasks"]]
    if "fault" in J:
        k = J["fault"].get("kill", {})
        L += ["", "## Killed Worker", "",
              f"worker-a's process group got SIGKILL while its Blender had run {k.get('blender_seconds')} s on task "
              f"`{k.get('task')}` (the Manager up {k.get('manager_uptime')} s). The task went "
              f"`{k.get('requeue_status')}` {k.get('requeue_seconds')} s after the kill (Manager up "
              f"{k.get('requeue_manager_uptime')} s). Flamenco 3.9 checks for Workers unseen for `worker_timeout` "
              f"({WORKER_TIMEOUT_S} s here) every 60 s, the first time 5 min after the Manager started "
              "(internal/manager/timeout_checker, compiled-in constants).", "",
              "| task | status | workers | history (s after submit, status) |", "|---|---|---|---|"]
        L += [f"| {x['name']} | {x['status']} | {', '.join(x['workers'])} | {x['history']} |"
              for x in J["fault"]["tasks"]]
    for key in ("failing-nocam", "failing-pano"):
        if key in J:
            s = J[key]
            L += ["", f"## Failing frame: {key}", "",
                  f"Task {s['tasks'][0]['status']} after {s['attempts']} attempts "
                  f"({', '.join(s['tasks'][0]['workers'])}); "
                  f"Blender's exit codes {s['exit_codes']}; `Saved:` lines: {s['saved_lines']}; files written: "
                  f"{s['files_written'] or 'none'}. Log lines:", "", "```"] + s["log_excerpt"] + ["```"]
    if "threads" in J:
        s = J["threads"]
        L += ["", "## Threads", "",
              f"worker-t1 runs Blender with `-t 1`: the engine's stats per task say threads = {s['stats_threads']}; "
              f"worker-a/-b (no -t): {s.get('other_workers_threads')}."]
    if r.get("failures"):
        L += ["", "## Failures", ""] + [f"- {f}" for f in r["failures"]]
    path.write_text("\n".join(L) + "\n")


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", type=pathlib.Path,
                    default=pathlib.Path(os.environ.get("LC_CACHE", "/var/cache/lightcuts")))
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "farm")
    a = ap.parse_args(argv)
    os.environ["LC_CACHE"] = str(a.cache.resolve())
    a.out.mkdir(parents=True, exist_ok=True)
    farm = Farm(a)
    atexit.register(farm.procs.stop_all)

    def on_signal(signum, _frame):
        raise SystemExit(f"signal {signum}")
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGHUP, on_signal)
    try:
        farm.run()
    except BaseException as e:  # noqa: BLE001  (report what failed, then stop everything)
        farm.failures.append(f"aborted: {type(e).__name__}: {e}")
        log(f"ABORTED: {type(e).__name__}: {e}")
        if not isinstance(e, (RuntimeError, SystemExit, KeyboardInterrupt)):
            import traceback
            traceback.print_exc()
    finally:
        farm.procs.stop_all()
        farm.report()
    if farm.failures:
        log(f"{len(farm.failures)} failure(s):\n  " + "\n  ".join(farm.failures))
        return 1
    log("all farm checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
