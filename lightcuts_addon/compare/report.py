"""Reports of comparisons: the Markdown report of one scene, the summary table of several
(README), and the chart of error against time."""
import json
import math
import pathlib

import numpy as np


def json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


CYCLES_SETTINGS_TEXT = (
    "Cycles: CPU, {light_paths}, "
    "world {world}, no denoising, no adaptive sampling, no path guiding, no clamping, light tree on, "
    "film exposure 1, fixed seeds (reference seed {ref_seed}, other Cycles renders seed {seed}), "
    "pixel filter {filter}. Lightcuts: the scene's settings ({lc}). Both: the scene's camera and "
    "resolution; metrics on linear scene-referred RGB from 32-bit float EXRs; viewing PNGs of the renders "
    "through the scene's view transform ({view}), difference images with the plain sRGB curve.")


def plot_sweep(reports, path):
    """Error against wall time for Lightcuts (error ratios) and Cycles (samples), one panel per
    scene, RMSE relative to the reference mean on top and FLIP below. Returns the path, or a
    text saying why the chart was skipped."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception as e:  # noqa: BLE001
        return f"skipped: matplotlib is not available ({e.__class__.__name__})"
    names = [n for n, r in reports.items() if r.get("sweep")]
    has_flip = any(row.get("flip") is not None for n in names for row in reports[n]["sweep"])
    nrows = 2 if has_flip else 1
    fig, axes = plt.subplots(nrows, len(names), figsize=(4.2 * len(names), 3.4 * nrows), squeeze=False)
    for j, name in enumerate(names):
        rep = reports[name]
        rows = rep["sweep"]
        for i, (key, label) in enumerate([("relative_rmse", "RMSE / reference mean"), ("flip", "mean FLIP")][:nrows]):
            ax = axes[i][j]
            for engine, colour, marker in (("lightcuts", "tab:orange", "o"), ("cycles", "tab:blue", "s")):
                pts = [(r["wall_seconds"], r[key], r["error_ratio"] if engine == "lightcuts" else r["samples"])
                       for r in rows if r["engine"] == engine and r.get(key) is not None and r[key] > 0]
                if not pts:
                    continue
                pts.sort()
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=marker, color=colour,
                        label="Lightcuts (error ratio)" if engine == "lightcuts" else "Cycles (samples)")
                for x, y, lab in pts:
                    ax.annotate(f"{lab:g}", (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7,
                                color=colour)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_xlabel("wall time [s]")
            ax.set_ylabel(label)
            if i == 0:
                ref = rep["cycles_reference"]
                ax.set_title(f"{name} {rep['resolution'][0]}x{rep['resolution'][1]} "
                             f"(ref. Cycles {ref['samples']} spp, {ref['wall_seconds']:.0f} s)", fontsize=9)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(str(path), dpi=100)
    plt.close(fig)
    return str(path)


def _fmt(v, spec=".4g"):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return format(v, spec)


def _pct(v):
    return "-" if v is None else f"{100 * v:+.2f}%"


def summary_row(rep):
    """Cells of the one-line summary of a scene (README table and report)."""
    lc, ref = rep["lightcuts"], rep["cycles_reference"]
    eq = rep.get("cycles_equal_time")
    cells = [rep["scene"], f"{rep['resolution'][0]}x{rep['resolution'][1]}",
             f"{ref['samples']} spp, {ref['wall_seconds']:.1f} s",
             f"{lc['wall_seconds']:.2f} s", _fmt(lc["shadow_rays_per_pixel"], ".1f"),
             _fmt(lc["metrics"]["relative_rmse"], ".4f"), _pct(lc["metrics"]["relative_mean_error"]),
             _fmt(lc["metrics"]["flip"], ".4f")]
    if eq:
        cells += [f"{eq['samples']} spp, {eq['wall_seconds']:.2f} s", _fmt(eq["metrics"]["relative_rmse"], ".4f"),
                  _pct(eq["metrics"]["relative_mean_error"]), _fmt(eq["metrics"]["flip"], ".4f"),
                  _closer(lc["metrics"], eq["metrics"])]
    else:
        cells += ["-"] * 5
    cells.append("yes" if rep["faithful"] else "no: " + "; ".join(rep["issues"]))
    return cells


SUMMARY_HEADER = ["scene", "pixels", "Cycles reference", "Lightcuts time", "LC shadow rays/px",
                  "LC rel. RMSE", "LC mean error", "LC FLIP", "Cycles equal time", "Cy rel. RMSE",
                  "Cy mean error", "Cy FLIP", "closer at equal time", "faithful"]


def _closer(lc_m, eq_m):
    key = "flip" if lc_m["flip"] is not None and eq_m["flip"] is not None else "rmse"
    return ("Lightcuts" if lc_m[key] < eq_m[key] else "Cycles") + f" ({'FLIP' if key == 'flip' else 'RMSE'})"


def markdown_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def markdown_report(rep):
    lc, ref = rep["lightcuts"], rep["cycles_reference"]
    eq = rep.get("cycles_equal_time")
    img = '<img src="{0}" width="{1}" style="image-rendering: pixelated" title="{0}">'
    w = max(256, rep["resolution"][0])
    L = [f"# Lightcuts against Cycles: {rep['scene']}", "",
         f"{rep['date']}, Blender {rep['blender']}, {rep['machine']}, {rep['resolution'][0]}x{rep['resolution'][1]} "
         "pixels.", ""]
    if rep["issues"]:
        L += ["**Not a faithful comparison.** Lightcuts does not render these parts of the scene as Cycles does:", ""]
        L += [f"- {i}" for i in rep["issues"]] + [""]
    else:
        L += ["Faithful: every material and light of the scene is one Lightcuts renders as Cycles does.", ""]
    L += ["## Settings", "", rep["settings_text"], "", f"Perceptual metric: {rep['flip']}.", ""]
    if rep.get("lightcuts_simulated"):
        L += ["What the Lightcuts render simulated: "
              + "; ".join(f"{k}: {v}" for k, v in rep["lightcuts_simulated"].items()) + ".", ""]
    metric_rows = [["Lightcuts", f"{lc['wall_seconds']:.2f}", _fmt(lc["shadow_rays_per_pixel"], ".1f"),
                    *_metric_cells(lc["metrics"])]]
    if eq:
        metric_rows.append([f"Cycles {eq['samples']} spp (equal time)", f"{eq['wall_seconds']:.2f}", "-",
                            *_metric_cells(eq["metrics"])])
    L += ["## Against the Cycles reference", "",
          f"Reference: Cycles {ref['samples']} samples/pixel, seed {ref['seed']}, {ref['wall_seconds']:.1f} s"
          + (f"; its own noise is about RMSE {ref['estimated_noise_rmse']:.3g} (estimated from the equal-time "
             "render's error)" if ref.get("estimated_noise_rmse") else "") + ".", "",
          markdown_table(["render", "wall s", "shadow rays/px", "RMSE", "RMSE/mean", "mean error",
                          "mean abs error/mean", "p99 rel. error", "FLIP", "mean within 1%"], metric_rows), ""]
    if eq:
        L += [f"Equal time: Lightcuts took {lc['wall_seconds']:.2f} s; Cycles with {eq['samples']} samples took "
              f"{eq['wall_seconds']:.2f} s ({eq['renders_to_match']} render(s) to match; fit "
              f"{eq['cycles_seconds_fit']['constant']:.2f} s + {eq['cycles_seconds_fit']['per_sample'] * 1000:.1f} ms"
              f"/sample). {eq['note']}".rstrip()
              + f" Closer to the reference: {_closer(lc['metrics'], eq['metrics'])}.",
              ""]
    L += ["## Images", "", "| Cycles reference | Lightcuts | " + ("Cycles equal time |" if eq else ""),
          "|---|---|" + ("---|" if eq else ""),
          f"| {img.format('cycles_reference.png', w)} | {img.format('lightcuts.png', w)} | "
          + (f"{img.format('cycles_equal_time.png', w)} |" if eq else ""),
          "| | difference | " + ("difference |" if eq else ""),
          f"| | {img.format('diff_lightcuts.png', w)} | "
          + (f"{img.format('diff_cycles_equal_time.png', w)} |" if eq else ""),
          "| | difference x16 | " + ("difference x16 |" if eq else ""),
          f"| | {img.format('diff_lightcuts_x16.png', w)} | "
          + (f"{img.format('diff_cycles_equal_time_x16.png', w)} |" if eq else "")]
    if rep["flip"].startswith("HDR"):
        L += ["| | FLIP | " + ("FLIP |" if eq else ""),
              f"| | {img.format('flip_lightcuts.png', w)} | "
              + (f"{img.format('flip_cycles_equal_time.png', w)} |" if eq else "")]
    L += [""]
    if lc.get("shadow_rays_max_per_pixel") is not None:
        L += ["Shadow rays per pixel (Lightcuts), black = 0, pale yellow = "
              f"{lc['shadow_rays_max_per_pixel']:.0f}, mean {lc['shadow_rays_per_pixel']:.1f}:", "",
              img.format("shadow_rays.png", w), "", img.format("shadow_rays_scale.png", w), ""]
    if rep.get("sweep"):
        L += ["## Sweep: error against time", ""]
        if str(rep.get("chart", "")).endswith(".png"):
            L += ["![error against time](sweep.png)", ""]
        else:
            L += [f"Chart {rep.get('chart')}.", ""]
        rows = [[r["engine"], _fmt(r["error_ratio"]), _fmt(r["samples"]), f"{r['wall_seconds']:.2f}",
                 _fmt(r["shadow_rays_per_pixel"], ".1f"), *_metric_cells(r)] for r in rep["sweep"]]
        L += [markdown_table(["engine", "error ratio", "samples", "wall s", "shadow rays/px", "RMSE", "RMSE/mean",
                              "mean error", "mean abs error/mean", "p99 rel. error", "FLIP", "mean within 1%"], rows),
              ""]
    L += ["Files: `*.exr` are the renders (linear, 32-bit float), `report.json` every figure.", ""]
    return "\n".join(L)


def _metric_cells(m):
    return [_fmt(m["rmse"]), _fmt(m["relative_rmse"], ".4f"), _pct(m["relative_mean_error"]),
            _fmt(m["relative_mean_abs_error"], ".4f"), _fmt(m["p99_relative_error"], ".4f"), _fmt(m["flip"], ".4f"),
            "yes" if m["mean_matches"] else "**no**"]


def write_summary(reports, out_dir, readme=None):
    """The table and chart of several scenes (README section); with `readme`, replace the
    text between the compare markers in that file."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = markdown_table(SUMMARY_HEADER, [summary_row(r) for r in reports.values()])
    chart = plot_sweep(reports, out_dir / "compare_cycles.png") if any(r.get("sweep") for r in reports.values()) \
        else "skipped: no sweep"
    first = next(iter(reports.values()))
    text = (f"Measured {first['date']} on {first['machine']}, Blender {first['blender']}.\n\n{table}\n")
    (out_dir / "compare_cycles.md").write_text(text)
    (out_dir / "compare_cycles.json").write_text(json.dumps(reports, indent=2, default=json_default))
    if readme:
        p = pathlib.Path(readme)
        src = p.read_text()
        a, b = "<!-- compare-cycles:begin -->", "<!-- compare-cycles:end -->"
        if a in src and b in src:
            head, rest = src.split(a, 1)
            _, tail = rest.split(b, 1)
            p.write_text(head + a + "\n" + text + b + tail)
    return table, chart
