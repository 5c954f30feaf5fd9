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
        return context.scene is not None and context.scene.camera is not None

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self, width=360)

    def _out_dir(self, context):
        name = pathlib.Path(bpy.data.filepath).stem or context.scene.name
        d = self.directory
        if d.startswith("//") and not bpy.data.filepath:
            return pathlib.Path(tempfile.gettempdir()) / "lightcuts_compare" / name
        return pathlib.Path(bpy.path.abspath(d)) / name

    def execute(self, context):
        from .compare import run
        scene = context.scene
        wm = context.window_manager
        opts = run.Options(out_dir=str(self._out_dir(context)), reference_samples=self.reference_samples,
                               reference_seconds=self.reference_seconds, equal_time=self.equal_time,
                               sweep=self.sweep, percent=self.percent)
        wm.progress_begin(0, 1000)

        def progress(frac, msg):
            wm.progress_update(int(1000 * frac))
            run.print_progress(frac, msg)
            if hasattr(context, "workspace") and context.workspace is not None:
                context.workspace.status_text_set(f"Lightcuts compare: {msg}")

        try:
            rep = run.compare(scene, opts, progress)
        except Exception as e:  # noqa: BLE001 (shown to the user, the scene is restored)
            self.report({'ERROR'}, f"Lightcuts compare failed: {e}")
            return {'CANCELLED'}
        finally:
            wm.progress_end()
            if hasattr(context, "workspace") and context.workspace is not None:
                context.workspace.status_text_set(None)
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
        self.report({'INFO'}, f"report: {os.path.join(opts.out_dir, 'report.md')}")
        return {'FINISHED'}


classes = (LIGHTCUTS_OT_compare_cycles,)


def register():
    for c in classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
