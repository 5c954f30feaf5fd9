"""Rendered shading in the 3D viewport: the engine's `view_update` and `view_draw`.

- `sync.py` keeps the exported scene up to date from the depsgraph's updates (main thread);
- `session.py` renders progressively on a thread of its own (no bpy);
- `display.py` draws the newest image with the `gpu` module through Blender's colour management.

`view_update` (main thread, on every depsgraph change) exports what changed and posts a snapshot;
`view_draw` (main thread, on every redraw) posts the view when it moved and draws the newest
image; the render thread calls the engine's `tag_redraw` whenever an image is ready. A world that
needs the Cycles bake is baked on a thread of its own; `tag_update` then brings it in.

`status()` reports the newest viewport's progress and timings (the `make test-viewport` run and
bench/viewport.py read it)."""
import threading
import time
import traceback
import weakref

from ..errors import RenderError
from ..settings import Settings
from .session import Session, View
from .sync import SceneSync

#: The viewports alive, newest last (weak: an engine's state goes with it).
_STATES = []


class _EngineRef:
    """Calls into the engine from other threads. Blender invalidates an engine's Python object when
    it frees the engine (a call then raises ReferenceError); a weak reference, where the class
    allows it, also lets the engine go and its `__del__` stop the session."""

    def __init__(self, engine):
        try:
            self._ref = weakref.ref(engine)
        except TypeError:
            self._ref = lambda: engine
        self.gone = False

    def call(self, name):
        e = self._ref()
        if e is None or self.gone:
            self.gone = True
            return False
        try:
            getattr(e, name)()
            return True
        except ReferenceError:
            self.gone = True
            return False


class ViewportState:
    """Everything one viewport keeps between calls."""

    def __init__(self, engine):
        self.engine = _EngineRef(engine)
        self.sync = SceneSync()
        self.session = Session(self._notify)
        self.display = None
        self.view = None
        self.world_thread = None
        self.world_done = None  # (BakeJob, its world) finished on the bake thread (the main thread installs it)
        self.world_error = None
        self.updates = 0
        self.last_update_seconds = 0.0
        self.created = time.perf_counter()  # when Blender first called the engine for this viewport
        self.closed = False
        #: Longest view_update / view_draw so far (seconds of Blender's main thread), and draws.
        self.main_thread = {"update_max": 0.0, "draw_max": 0.0, "draws": 0}
        self.first_update = None  # (start, end) of the first view_update
        _STATES.append(weakref.ref(self))

    def _notify(self):
        if not self.engine.call("tag_redraw"):
            self.session.close(wait=False)

    # -- main thread ----------------------------------------------------------------------
    def update(self, depsgraph, updates=None, engine=None, context=None):
        t0 = time.perf_counter()
        what = "scene"
        if self.updates == 0:
            _warm_up_gpu()
        try:
            changed = False
            if self.world_done is not None:
                (job, result), self.world_done = self.world_done, None
                if self.sync.world_baked(job, result):
                    changed, what = True, "world baked"
            if self.sync.mesh is None:
                self.sync.full(depsgraph)
                changed, what = True, "first sync"
            else:
                changed = self.sync.update(depsgraph, updates) or changed
            self.sync.error = None
        except Exception as e:  # noqa: BLE001 (the viewport must not take Blender down)
            if not isinstance(e, RenderError):
                traceback.print_exc()
            self.sync.error = str(e) if isinstance(e, RenderError) else \
                f"internal error ({type(e).__name__}: {e}); the traceback is in the console"
            self.sync.mesh, changed = None, True  # export everything again at the next change
        self.updates += 1
        self.last_update_seconds = time.perf_counter() - t0
        self.main_thread["update_max"] = max(self.main_thread["update_max"], self.last_update_seconds)
        if self.first_update is None:
            self.first_update = (t0, time.perf_counter())
        if changed and self.sync.mesh is not None:
            # The view too when Blender gives it here (it does in view_update): the first image need
            # not wait for the first view_draw.
            view = self._view(engine, context, depsgraph.scene) if context is not None else None
            if view is not None:
                self.view = view
            self.session.post(snapshot=self.sync.snapshot(), view=view, what=what)
        elif changed:
            self.session.post(snapshot=_error_snapshot(self.sync.error), what=what)
        self._start_world_bake()

    def _start_world_bake(self):
        job = self.sync.world_job
        if job is None or (self.world_thread is not None and self.world_thread.is_alive()):
            return

        def bake():
            try:
                job.run(nice=10)  # the render thread's first images come first
                result = self.sync.world_from_bake(job)
            except (RuntimeError, OSError, ValueError) as e:
                self.world_error = str(e)
                return
            if self.sync.world_job is job:
                self.world_done = (job, result)
                self.engine.call("tag_update")
                self.engine.call("tag_redraw")

        self.world_thread = threading.Thread(target=bake, name="lightcuts-world-bake", daemon=True)
        self.world_thread.start()

    def draw(self, engine, context, depsgraph):
        t0 = time.perf_counter()
        try:
            self._draw(engine, context, depsgraph)
        finally:
            m = self.main_thread
            m["draws"] += 1
            m["draw_max"] = max(m["draw_max"], time.perf_counter() - t0)

    def _draw(self, engine, context, depsgraph):
        scene = depsgraph.scene
        if self.world_done is not None:
            self.update(depsgraph, ())  # in case Blender did not call view_update after tag_update
        elif self.sync.settings is not None and Settings.from_scene(scene) != self.sync.settings:
            self.update(depsgraph, ())  # a setting changed without a depsgraph update
        view = self._view(engine, context, scene)
        if view is not None and view != self.view:
            self.view = view
            self.session.post(view=view, what="view")
        frame = self.session.frame
        if frame is not None and self.sync.visible is None:
            self.sync.settle(depsgraph)  # the incremental updates' bookkeeping, once the first image is out
        if self.display is None:
            from .display import Display  # gpu exists only where there is a window
            self.display = Display()
        self.display.draw(engine, scene, frame)
        if frame is not None:
            self.session.drawn(frame)
        engine.update_stats("", self.status_line(frame))

    @staticmethod
    def _view(engine, context, scene):
        region, rv3d = getattr(context, "region", None), getattr(context, "region_data", None)
        if region is None or rv3d is None:
            return None
        return View(tuple(map(tuple, rv3d.view_matrix)), tuple(map(tuple, rv3d.window_matrix)), region.width,
                    region.height, max(1, int(engine.get_preview_pixel_size(scene))))

    def status_line(self, frame):
        error = self.sync.error or self.session.error
        if error:
            return f"Lightcuts error: {error}"
        if frame is None:
            return "Lightcuts | exporting" if self.sync.mesh is None else "Lightcuts | rendering"
        text = "Lightcuts | " + frame.status
        if frame.final:
            text += f" | done in {frame.seconds:.2f} s"
        if self.sync.world_job is not None:
            text += " | baking the world with Cycles"
        return text

    def free(self):
        self.closed = True
        self.session.close(wait=False)
        if self.sync.world_job is not None and (self.world_thread is None or not self.world_thread.is_alive()):
            self.sync.world_job.discard()
        self.display = None


def _warm_up_gpu():
    """Compile the image shader now, while the render thread makes the first image, rather than at
    its first draw (in software OpenGL the compilation takes a noticeable fraction of a second)."""
    try:
        import gpu
        gpu.shader.from_builtin('IMAGE')
    except Exception:  # noqa: BLE001 (no GPU context here: it compiles at the first draw instead)
        pass


def _error_snapshot(message):
    from .sync import Snapshot
    return Snapshot(None, None, 0, 0, 0, 0, 0, error=message)


def _state(engine):
    st = getattr(engine, "_lc_viewport", None)
    if st is None:
        st = ViewportState(engine)
        engine._lc_viewport = st
    return st


def view_update(engine, context, depsgraph):
    _state(engine).update(depsgraph, engine=engine, context=context)


def view_draw(engine, context, depsgraph):
    try:
        _state(engine).draw(engine, context, depsgraph)
    except Exception:  # noqa: BLE001 (an exception here would repeat on every redraw; say it once)
        st = _state(engine)
        if not getattr(st, "_draw_failed", False):
            traceback.print_exc()
            st._draw_failed = True


def free(engine):
    st = getattr(engine, "_lc_viewport", None)
    if st is not None:
        st.free()
        engine._lc_viewport = None


def states():
    """The viewports alive (engines not freed), oldest first."""
    _STATES[:] = [r for r in _STATES if r() is not None and not r().closed]
    return [r() for r in _STATES]


def status():
    """The newest viewport's progress and timings, as plain data (None without a viewport)."""
    live = states()
    if not live:
        return None
    st = live[-1]
    s = st.session
    f = s.frame
    return {
        "generation": s.generation,
        "frame": None if f is None else {"generation": f.generation, "level": f.level, "levels": f.levels,
                                         "final": f.final, "complete": f.complete, "pixel_size": f.pixel_size,
                                         "size": [f.width, f.height], "seconds": f.seconds},
        "error": st.sync.error or s.error,
        "timings": {g: vars(t) for g, t in s.timings.items()},
        "rebuilds": dict(s.rebuilds),
        "work": dict(st.sync.work),
        "updates": st.updates,
        "last_update_seconds": st.last_update_seconds,
        "created": st.created,
        "main_thread": dict(st.main_thread),
        "first_update": st.first_update,
        "world_baking": st.sync.world_job is not None,
        "world_error": st.world_error,
    }
