"""Operators: Compare with Cycles (Render Properties > Lightcuts)."""
import os
import pathlib
import tempfile

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty


class LIGHTCUTS_OT_compare_cycles(bpy.types.Operator):
    """Render the scene with Cycles (direct light only) and with Lightcuts, and write both images,
    their differences, a shadow-ray image and a report of times and errors"""
    bl_idname = "lightcuts.compare_cycles"
    bl_label = "Compare with Cycles"
    bl_options = {'REGISTER'}

    directory: StringProperty(name="Output Folder", subtype='DIR_PATH', default="//lightcuts_compare/",
                              description="Where the images and the report go (// = next to the .blend)")
    reference_samples: IntProperty(name="Reference Samples", default=1024, min=16, soft_max=16384,
                                   description="Samples per pixel of the converged Cycles reference")
    reference_seconds: FloatProperty(name="Reference Time Budget", default=0.0, min=0.0, unit='TIME_ABSOLUTE',
                                     description="If above 0, a time budget for the reference instead of the "
                                                 "sample count (seconds)")
    equal_time: BoolProperty(name="Cycles at Equal Time", default=True,
                             description="Also render Cycles with as many samples as fit in Lightcuts' time")
    sweep: BoolProperty(name="Sweep", default=False,
                        description="Lightcuts at several error ratios and Cycles at several sample counts, "
                                    "error against time on one chart")
    percent: IntProperty(name="Resolution %", default=0, min=0, max=100,
                         description="Resolution percentage for the comparison (0 = the scene's)")

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.scene.camera is not None and CompareJob.current is None

    def _out_dir(self, context):
        name = pathlib.Path(bpy.data.filepath).stem or context.scene.name
        d = self.directory
        if d.startswith("//") and not bpy.data.filepath:
            return pathlib.Path(tempfile.gettempdir()) / "lightcuts_compare" / name
        return pathlib.Path(bpy.path.abspath(d)) / name

    def _options(self, context):
        from .compare import run
        return run.Options(out_dir=str(self._out_dir(context)), reference_samples=self.reference_samples,
                           reference_seconds=self.reference_seconds, equal_time=self.equal_time,
                           sweep=self.sweep, percent=self.percent)

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self, width=360)

    def execute(self, context):
        """With a window (the dialog's OK), a modal job: one step (a render or two) per timer
        event, Blender's UI answering in between, Esc cancels. Without one (scripts,
        `blender -b`), the whole comparison at once."""
        if context.window is not None and not bpy.app.background:
            return self._start_modal(context)
        job = CompareJob(context.scene, self._options(context))
        while job.step():
            pass
        return self._finish(job)

    def modal(self, context, event):
        job = self._job
        if event.type == 'ESC':
            job.cancel()
            self._end(context)
            self.report({'WARNING'}, "Lightcuts compare cancelled; the scene's settings are restored")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        more = job.step()
        context.window_manager.progress_update(int(1000 * job.fraction))
        _redraw(context)
        if more:
            return {'RUNNING_MODAL'}
        self._end(context)
        return self._finish(job)

    def _start_modal(self, context):
        wm = context.window_manager
        self._job = CompareJob(context.scene, self._options(context))
        wm.progress_begin(0, 1000)
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        bpy.types.STATUSBAR_HT_header.prepend(_draw_status)
        return {'RUNNING_MODAL'}

    def _end(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        bpy.types.STATUSBAR_HT_header.remove(_draw_status)
        _redraw(context)

    def _finish(self, job):
        if job.error is not None:
            self.report({'ERROR'}, f"Lightcuts compare failed: {job.error}")
            return {'CANCELLED'}
        rep = job.report
        lc = rep["lightcuts"]
        msg = (f"Lightcuts {lc['wall_seconds']:.2f} s, RMSE {lc['metrics']['rmse']:.4g}"
               + (f", FLIP {lc['metrics']['flip']:.4f}" if lc['metrics']['flip'] is not None else ""))
        eq = rep.get("cycles_equal_time")
        if eq:
            msg += (f"; Cycles {eq['samples']} spp {eq['wall_seconds']:.2f} s, RMSE {eq['metrics']['rmse']:.4g}"
                    + (f", FLIP {eq['metrics']['flip']:.4f}" if eq['metrics']['flip'] is not None else ""))
        self.report({'INFO'}, msg)
        for issue in rep["issues"]:
            self.report({'WARNING'}, f"not faithful: {issue}")
        if rep["flip"].startswith("skipped"):
            self.report({'WARNING'}, f"FLIP {rep['flip']}")
        if str(rep.get("chart", "")).startswith("skipped"):
            self.report({'WARNING'}, f"chart {rep['chart']}")
        self.report({'INFO'}, f"report: {os.path.join(job.opts.out_dir, 'report.md')}")
        return {'FINISHED'}


class CompareJob:
    """One comparison driven step by step (compare.run.compare_steps): `step()` runs up to the
    next render boundary and says whether there is more; `cancel()` stops it, restoring the scene
    and removing its temporary files. The modal operator and scripts drive the same object."""
    current = None  # the running job, for the status bar and the panel

    def __init__(self, scene, opts):
        from .compare import run
        self.opts = opts
        self.fraction, self.message = 0.0, "starting"
        self.report, self.error = None, None
        self._steps = run.compare_steps(scene, opts, self._progress)
        CompareJob.current = self

    def _progress(self, frac, msg):
        from .compare import run
        self.fraction, self.message = frac, msg
        run.print_progress(frac, msg)

    def step(self):
        try:
            next(self._steps)
            return True
        except StopIteration as done:
            self.report = done.value
        except Exception as e:  # noqa: BLE001 (shown to the user; the scene is restored by the generator)
            self.error = e
        self._done()
        return False

    def cancel(self):
        self._steps.close()
        self.error = "cancelled"
        self._done()

    def _done(self):
        if CompareJob.current is self:
            CompareJob.current = None


def _draw_status(self, _context):
    job = CompareJob.current
    if job is None:
        return
    row = self.layout.row()
    row.label(text="Compare with Cycles", icon='IMAGE_REFERENCE')
    if hasattr(row, "progress"):  # Blender 4.0+
        row.progress(factor=job.fraction, type='BAR', text=job.message)
    else:
        row.label(text=f"{100 * job.fraction:.0f}% {job.message}")
    row.label(text="Esc: cancel", icon='EVENT_ESC')


def _redraw(context):
    screen = getattr(context, "screen", None)
    for area in (screen.areas if screen is not None else ()):
        if area.type in {'PROPERTIES', 'STATUSBAR'}:
            area.tag_redraw()


classes = (LIGHTCUTS_OT_compare_cycles,)


def register():
    for c in classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
