"""The viewport's render thread: progressive images of the newest scene snapshot and view, off
Blender's main thread. Knows nothing of bpy.

The main thread posts what changed (`post`: a `sync.Snapshot`, a `View`, or both); the thread
abandons the image in progress at the next ray batch (the pipeline's `should_stop`), brings its
`pipeline.Renderer` up to date with the least work the snapshot's versions allow, and renders the
view in levels (`levels`):

1. coarse: pixels of 16, 8, 4, 2 screen pixels and then 1 (fewer on small regions: the first
   level has about `FIRST_PIXELS` pixels) at a larger error ratio (`COARSE_ERROR_RATIO`) and one
   eye ray per pixel, each level shown as soon as its first rows are done (the previous level,
   enlarged, fills the rest);
2. final: the scene's own settings at the region's resolution (Blender's *Viewport > Pixel Size*
   divides it), its error ratio and samples per pixel.

Every finished chunk of rows is published as a `Frame`, and `notify` (the engine's `tag_redraw`)
asks Blender to draw it. Renderer rebuilds, cheapest first: the view alone re-traces; lights alone
call `Renderer.rebuild_lights`; materials alone `Renderer.update_materials` (plus the lights when
emitters or VPLs follow them); geometry, the world or a setting build a new Renderer.
"""
import math
import threading
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from ..errors import RenderError
from ..export.camera import view_rays
from ..pipeline import Renderer
from ..wavefront import Cancelled

#: Pixels of the first, coarsest image at most (its pixel size is a power of two up to 16).
FIRST_PIXELS = 1200
#: Error ratio of the coarse levels (the scene's own ratio when it is larger). Measured on
#: many_lights: 0.1 casts a third of the shadow rays of 0.02 and moves the image mean by 0.5%.
COARSE_ERROR_RATIO = 0.1
#: Pixels rendered between two looks at the clock for publishing (and at most between abandon checks
#: beyond the pipeline's own per-batch check).
CHUNK_PIXELS = 8192
#: Publish a level's partial image at most this often (texture uploads cost the main thread).
PUBLISH_INTERVAL = 0.1
#: Timings kept (one per posted change).
TIMINGS_KEPT = 256
#: After the first image of a change the thread waits this long at most for Blender to draw it: the
#: main thread needs a core (and the GIL) to draw, and the first image is the one the user waits for.
FIRST_DRAW_WAIT = 0.05


@dataclass(frozen=True)
class View:
    """What the region shows: its matrices (tuples, so that views compare), its size in screen
    pixels and the pixel size of the final level (Blender's Viewport > Pixel Size)."""
    view_matrix: tuple
    window_matrix: tuple
    width: int
    height: int
    pixel_size: int = 1


@dataclass(frozen=True)
class Level:
    pixel_size: int  # screen pixels per image pixel
    error_ratio: float
    spp: int
    final: bool

    def size(self, view):
        return math.ceil(view.width / self.pixel_size), math.ceil(view.height / self.pixel_size)


def levels(view, settings):
    """The progressive schedule of `view` (module docstring)."""
    base = max(1, int(view.pixel_size))
    px = max(1, view.width * view.height) / base ** 2
    s = 1
    while px / (s * s) > FIRST_PIXELS and s < 16:
        s *= 2
    coarse = max(COARSE_ERROR_RATIO, settings.error_ratio)
    out = []
    while s >= 1:
        out.append(Level(s * base, coarse, 1, False))
        s //= 2
    final = Level(base, settings.error_ratio, settings.spp, True)
    if out[-1].error_ratio == final.error_ratio and final.spp == 1:
        out.pop()
    return out + [final]


@dataclass
class Frame:
    """One published image: linear RGBA (rows bottom to top) of `width` x `height` pixels of
    `pixel_size` screen pixels each."""
    rgba: np.ndarray
    width: int
    height: int
    pixel_size: int
    generation: int
    level: int
    levels: int
    final: bool  # the last level, complete
    complete: bool  # this level complete
    seconds: float  # since the change it shows was posted
    status: str = ""


@dataclass
class Timing:
    """When the images of one change appeared (perf_counter seconds), for the statistics."""
    posted: float
    what: str
    first_image: float = None
    final_image: float = None
    first_drawn: float = None
    final_drawn: float = None
    levels: list = field(default_factory=list)  # (level, pixel size, seconds after posted, complete)


class Session:
    """The render thread of one viewport (module docstring)."""

    def __init__(self, notify):
        self._notify = notify
        self._cond = threading.Condition()
        self._generation = 0
        self._snapshot = None
        self._view = None
        self._todo = False
        self._stop = False
        self._what = []
        self.frame = None  # the newest Frame (read by the main thread)
        self.error = None
        self.timings = {}  # generation -> Timing of the change it shows (the newest TIMINGS_KEPT)
        self.renderer = None
        self._built = None  # the snapshot versions the renderer was built from
        self._drawn = threading.Event()
        self.rebuilds = {"renderer": 0, "lights": 0, "materials": 0, "view": 0}
        self._thread = threading.Thread(target=self._run, name="lightcuts-viewport", daemon=True)
        self._thread.start()

    # -- main thread ----------------------------------------------------------------------
    def post(self, snapshot=None, view=None, what="change"):
        """The newest scene and/or view; abandons the image in progress."""
        with self._cond:
            if snapshot is not None:
                self._snapshot = snapshot
            if view is not None:
                self._view = view
            if self._snapshot is None or self._view is None:
                return
            self._generation += 1
            self.timings[self._generation] = Timing(time.perf_counter(), what)
            self.timings.pop(self._generation - TIMINGS_KEPT, None)
            self._todo = True
            self._cond.notify()

    @property
    def generation(self):
        return self._generation

    def drawn(self, frame):
        """The main thread drew `frame` (for the time to the first image on screen)."""
        t = self._timing(frame.generation)
        if t is not None:
            now = time.perf_counter()
            if t.first_drawn is None:
                t.first_drawn = now
            if frame.final and t.final_drawn is None:
                t.final_drawn = now
        self._drawn.set()

    def close(self, wait=True):
        with self._cond:
            self._stop = True
            self._cond.notify()
        if wait and threading.current_thread() is not self._thread:
            self._thread.join(timeout=30)

    @property
    def alive(self):
        return self._thread.is_alive()

    # -- render thread ----------------------------------------------------------------------
    def _timing(self, generation):
        return self.timings.get(generation)

    def _run(self):
        try:
            while True:
                with self._cond:
                    while not self._todo and not self._stop:
                        self._cond.wait()
                    if self._stop:
                        return
                    self._todo = False
                    gen, snap, view = self._generation, self._snapshot, self._view
                stop = lambda gen=gen: self._stop or self._generation != gen  # noqa: E731
                try:
                    self.error = snap.error
                    if snap.error:
                        self._publish_error(gen, snap.error)
                        continue
                    self._prepare(snap)
                    if stop():
                        continue
                    self._refine(gen, snap, view, stop)
                except Cancelled:
                    continue
                except RenderError as e:
                    self.error = str(e)
                    self._publish_error(gen, str(e))
                except Exception as e:  # noqa: BLE001 (the thread must survive a bug; say it)
                    traceback.print_exc()
                    self.error = f"internal error ({type(e).__name__}: {e}); the traceback is in the console"
                    self._publish_error(gen, self.error)
        finally:
            if self.renderer is not None:
                self.renderer.close()
                self.renderer = None

    def _prepare(self, snap):
        """Bring the renderer up to date with `snap`, rebuilding the least."""
        r, built = self.renderer, self._built
        versions = (snap.geometry, snap.materials, snap.lights, snap.world, snap.settings_version)
        if r is not None and built == versions:
            return
        if r is None or built[0] != snap.geometry or built[3] != snap.world or built[4] != snap.settings_version:
            if r is not None:
                r.close()
                self.renderer = None
            r = Renderer(snap.scene, snap.settings)
            self.rebuilds["renderer"] += 1
        else:
            if built[1] != snap.materials:
                r.update_materials(snap.scene.mesh)
                self.rebuilds["materials"] += 1
            if built[2] != snap.lights or (built[1] != snap.materials and r.vpls is not None):
                r.rebuild_lights(snap.scene.lights, snap.scene.emitters)
                self.rebuilds["lights"] += 1
        self._built = versions
        self.renderer = r

    def _refine(self, gen, snap, view, stop):
        r = self.renderer
        final_settings = r.settings
        sched = levels(view, final_settings)
        t0 = self._timing(gen).posted if self._timing(gen) else time.perf_counter()
        prev = None
        try:
            for li, lev in enumerate(sched):
                w, h = lev.size(view)
                img = np.zeros((h, w, 4), np.float32)
                if prev is not None:
                    # The previous level, enlarged, until this one's rows arrive.
                    k = prev.pixel_size // lev.pixel_size
                    up = np.repeat(np.repeat(prev.rgba, k, axis=0), k, axis=1)
                    img[:min(h, up.shape[0]), :min(w, up.shape[1])] = up[:h, :w]
                integrator = final_settings.integrator
                if not lev.final and integrator == 'RECONSTRUCTION':
                    integrator = 'LIGHTCUTS'  # reconstruction cuts pay off with many samples only
                # The level's settings: the pipeline reads them at render time.
                r.settings = final_settings.with_(error_ratio=lev.error_ratio, integrator=integrator)
                rows = max(1, CHUNK_PIXELS // (w * lev.spp))
                last_pub = 0.0
                for y0 in range(0, h, rows):
                    nh = min(rows, h - y0)
                    cam = view_rays(view.view_matrix, view.window_matrix, view.width, view.height,
                                    (0, y0, w, nh), spp=lev.spp, seed=final_settings.seed, pixel_size=lev.pixel_size)
                    out = r.render(cam, w * nh, lev.spp, should_stop=stop, wanted=("Combined",), width=w)
                    img[y0:y0 + nh] = out.combined.reshape(nh, w, 4)
                    done = y0 + nh >= h
                    now = time.perf_counter()
                    if done or now - last_pub >= PUBLISH_INTERVAL:
                        last_pub = now
                        self._publish(Frame(img.copy(), w, h, lev.pixel_size, gen, li, len(sched), lev.final and done,
                                            done, now - t0, self._status(li, sched, r)), gen)
                    if stop():
                        raise Cancelled()
                prev = self.frame
        finally:
            r.settings = final_settings

    def _status(self, li, sched, r):
        lev = sched[li]
        what = "final" if lev.final else f"coarse {lev.pixel_size}x"
        return f"{what} ({li + 1}/{len(sched)}) | {r.light_count} point lights"

    def _publish(self, frame, gen):
        if self._generation != gen:
            return  # abandoned: a newer change is on its way
        self._drawn.clear()
        self.frame = frame
        t = self._timing(gen)
        first = t is not None and t.first_image is None
        if t is not None:
            if first:
                t.first_image = time.perf_counter()
            if frame.complete:
                t.levels.append((frame.level, frame.pixel_size, frame.seconds, True))
            if frame.final:
                t.final_image = time.perf_counter()
        self._notify()
        if first:
            self._drawn.wait(FIRST_DRAW_WAIT)

    def _publish_error(self, gen, message):
        self.frame = None
        self._notify()
