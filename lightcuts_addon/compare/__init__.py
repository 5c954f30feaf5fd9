"""Compare Lightcuts with Cycles: same scene, camera and resolution; accuracy against time.

Renders a converged Cycles reference, Lightcuts with the scene's settings, and Cycles at the
same wall time as the Lightcuts render, then writes both images, their differences (x1 and
x16), a false-colour shadow-ray image, FLIP error maps and a report (Markdown + JSON) with
render times, shadow rays per pixel, RMSE, relative mean error and FLIP. A sweep mode renders
Lightcuts at several error ratios and Cycles at several sample counts and plots error against
time for both on one chart.

Metrics are computed on linear scene-referred values read back from 32-bit float EXRs, never
on PNGs; only the viewing PNGs of the renders go through the scene's view transform.

Command line (from the repository root, with the .venv python; installs the extension built
in dist/ into a private user directory first, like tools/blender_env.py):

    python -m lightcuts_addon.compare scene.blend [--out DIR] [--reference-samples N | --reference-seconds S]
                                      [--sweep] [--percent P] [--no-equal-time]

Inside Blender: Render Properties > Lightcuts > Compare with Cycles (operators.py).

Modules: `metrics` (image metrics, the reference-noise correction), `images` (PNG, difference
and false-colour images), `cycles` (rendering both engines, Cycles' settings and timing), `run`
(one comparison), `report` (Markdown, summary table, chart), `__main__` (the command line).
"""
