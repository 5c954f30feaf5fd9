"""The pure part of the convergence benchmark (numpy only, no bpy): the per-pixel speckle
test, the time each engine needs to reach an error (log-log interpolation on the lower envelope
of its measured points), the ratio of two such times, the Markdown tables and the charts.
Tested on synthetic numbers by tests/test_convergence_bench.py."""
import math

import numpy as np

TARGETS = (0.10, 0.05, 0.02, 1e-2)

# Kinds of a time-to-target result.
INTERPOLATED = "interpolated"  # between two measured points (or at one)
AT_MOST = "at_most"            # the fastest measured point is already below the target
NOT_REACHED = "not_reached"    # no measured point is below the target
UNRESOLVED = "unresolved"      # none is below, but the best is below what the reference can resolve
NO_DATA = "no_data"


# --- per-pixel speckles -------------------------------------------------------------------------

def pixel_noise_sigma(ref, other, ref_samples, other_samples):
    """Per-pixel standard deviation of the reference's channel mean, from a second render of
    another seed with fewer samples: (other - ref)^2 / (N/M + 1) (as the image-wide estimate in
    compare/metrics.py), averaged over each pixel's 3x3 neighbourhood to steady the estimate."""
    d = np.asarray(other, np.float64).mean(-1) - np.asarray(ref, np.float64).mean(-1)
    var = d * d / (float(ref_samples) / float(other_samples) + 1.0)
    p = np.pad(var, 1, mode="edge")
    h, w = var.shape
    smooth = sum(p[i:i + h, j:j + w] for i in range(3) for j in range(3)) / 9.0
    return np.sqrt(smooth)


def speckles(img, ref, sigma, factor=3.0, max_relative_noise=0.1, floor=0.01):
    """Pixels whose channel mean is above `factor` times the reference's where the reference is
    converged: its per-pixel noise `sigma` at most `max_relative_noise` of its value, and the
    value above `floor` times the image mean (a black pixel has no 3x). Returns (count, fraction
    of all pixels, fraction of pixels where the reference counts as converged)."""
    a = np.asarray(img, np.float64).mean(-1)
    b = np.asarray(ref, np.float64).mean(-1)
    converged = (b > floor * float(b.mean())) & (sigma <= max_relative_noise * b)
    above = converged & (a > factor * b)
    n = a.size
    return int(above.sum()), float(above.sum()) / n, float(converged.sum()) / n


# --- time to reach an error ---------------------------------------------------------------------

def _points(points):
    """(seconds, error, unresolved) of (seconds, error[, floor]) points with a finite error and a
    positive time. An error below its `floor` (what the reference's own noise lets one resolve)
    counts as the floor, flagged unresolved: the true error is somewhere below it."""
    out = []
    for p in points:
        t, e = p[0], p[1]
        floor = float(p[2]) if len(p) > 2 and p[2] else 0.0
        if t is None or e is None or not (math.isfinite(t) and math.isfinite(e)) or t <= 0:
            continue
        out.append((float(t), max(float(e), floor), float(e) < floor))
    return out


def _envelope(points):
    front = []
    for t, e, unresolved in sorted(_points(points)):
        if not front or e < front[-1][1]:
            front.append((t, e, unresolved))
    return front


def lower_envelope(points):
    """The measured (seconds, error) points that no faster point beats: sorted by time, each
    with a lower error than every faster one. Settings that cost more and give no less error
    are not on the way to any target."""
    return [(t, e) for t, e, _ in _envelope(points)]


def time_to_reach(points, target):
    """(seconds, kind, best) for an engine to reach relative error `target`, from its measured
    (seconds, error[, floor]) points: on the lower envelope, the first segment that crosses the
    target, interpolated linearly in log(time)-log(error). `best` is the envelope's last
    (lowest-error) point. kind AT_MOST: the fastest point is already below (the time is an upper
    bound); NOT_REACHED: no point is below (seconds None); UNRESOLVED: not reached, but the best
    point's error is below what the reference resolves (it may well be below the target);
    NO_DATA: no points."""
    front = _envelope(points)
    if not front:
        return None, NO_DATA, None
    best = front[-1][:2]
    if front[0][1] <= target:
        return front[0][0], AT_MOST, best
    for (t0, e0, _), (t1, e1, _) in zip(front, front[1:]):
        if e1 <= target:
            if e1 <= 0:  # an error measured as 0 (below the reference's noise): the point itself
                return t1, INTERPOLATED, best
            f = (math.log(e0) - math.log(target)) / (math.log(e0) - math.log(e1))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), INTERPOLATED, best
    return None, (UNRESOLVED if front[-1][2] else NOT_REACHED), best


def error_at_time(points, seconds):
    """An engine's error at `seconds`, interpolated in log-log on its lower envelope; None
    outside the measured time range."""
    front = lower_envelope(points)
    if not front or seconds < front[0][0] or seconds > front[-1][0]:
        return None
    for (t0, e0), (t1, e1) in zip(front, front[1:] + [front[-1]]):
        if t0 <= seconds <= t1:
            if t1 == t0 or e0 <= 0 or e1 <= 0:
                return e0
            f = (math.log(seconds) - math.log(t0)) / (math.log(t1) - math.log(t0))
            return math.exp(math.log(e0) + f * (math.log(e1) - math.log(e0)))
    return front[-1][1]


def time_ratio(slow, fast):
    """(value, relation) of `slow`'s time over `fast`'s, each a time_to_reach result: relation
    "=" for two interpolated times, ">" / "<" / ">=" / "<=" where one is a bound (a time above
    the engine's longest run when not reached, below its fastest when AT_MOST), None when
    nothing can be said."""
    ts, ks, bs = slow
    tf, kf, bf = fast
    if ks == NO_DATA or kf == NO_DATA:
        return None, None
    if ks == INTERPOLATED and kf == INTERPOLATED:
        return ts / tf, "="
    if ks == NOT_REACHED and kf in (INTERPOLATED, AT_MOST):
        return bs[0] / tf, ">"          # slow needs more than its longest run, fast at most tf
    if kf == NOT_REACHED and ks in (INTERPOLATED, AT_MOST):
        return ts / bf[0], "<"
    if ks == INTERPOLATED and kf == AT_MOST:
        return ts / tf, ">="
    if ks == AT_MOST and kf == INTERPOLATED:
        return ts / tf, "<="
    return None, None


# --- tables -------------------------------------------------------------------------------------

def fmt_seconds(s):
    return "-" if s is None else (f"{s:.2f} s" if s < 10 else f"{s:.0f} s" if s < 1000 else f"{s / 60:.0f} min")


def fmt_error(e):
    return "-" if e is None or not math.isfinite(e) else f"{100 * e:.1f}%" if e >= 0.001 else f"{100 * e:.2f}%"


def fmt_time_cell(result):
    t, kind, best = result
    if kind == INTERPOLATED:
        return fmt_seconds(t)
    if kind == AT_MOST:
        return "<= " + fmt_seconds(t)
    if kind == NOT_REACHED:
        return f"not reached (best {fmt_error(best[1])})"
    if kind == UNRESOLVED:
        return f"unresolved (< {fmt_error(best[1])} at {fmt_seconds(best[0])})"
    return "-"


def fmt_ratio(ratio):
    value, rel = ratio
    if value is None:
        return "-"
    v = f"{value:.2g}" if value < 10 else f"{value:.0f}"
    return v if rel == "=" else f"{rel} {v}".replace(">=", "≥").replace("<=", "≤")


def target_rows(points_by_engine, lightcuts, cycles, targets=TARGETS):
    """Per target: (target, Lightcuts result, Cycles result, Cycles time over Lightcuts time).
    `points_by_engine`: {name: [(seconds, error)]}; `lightcuts` is a list of names whose points
    together make the Lightcuts curve (every integrator and setting: the user picks the best),
    `cycles` likewise for Cycles."""
    lc_points = [p for name in lightcuts for p in points_by_engine.get(name, [])]
    cy_points = [p for name in cycles for p in points_by_engine.get(name, [])]
    out = []
    for target in targets:
        a = time_to_reach(lc_points, target)
        b = time_to_reach(cy_points, target)
        out.append((target, a, b, time_ratio(b, a)))
    return out


def markdown_target_table(scene_points, lightcuts, cycles, ref_noise=None, targets=TARGETS):
    """The README table: one row per scene, for each target the time of Lightcuts (best of
    `lightcuts` engine names), of Cycles (best of `cycles`), and Cycles' time over Lightcuts'. `scene_points`:
    {scene: {engine name: [(seconds, error)]}}; `ref_noise`: {scene: relative noise of the
    reference} (a column, so that errors near it read as what they are)."""
    head = ["scene"] + (["ref. noise"] if ref_noise else [])  # noise: a number or a text per scene
    for t in targets:
        p = f"{100 * t:g}%"
        head += [f"LC {p}", f"Cycles {p}", "ratio"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scene, pts in scene_points.items():
        n = ref_noise.get(scene) if ref_noise else None
        cells = [scene] + ([n if isinstance(n, str) else fmt_error(n)] if ref_noise else [])
        for _, a, b, r in target_rows(pts, lightcuts, cycles, targets):
            cells += [fmt_time_cell(a), fmt_time_cell(b), fmt_ratio(r)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown_engine_table(scene_points, engines, targets=TARGETS):
    """Every engine configuration's time to each target, one row per (scene, engine)."""
    head = ["scene", "engine"] + [f"{100 * t:g}%" for t in targets] + ["lowest error (time)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scene, pts in scene_points.items():
        for name in engines:
            if not pts.get(name):
                continue
            front = _envelope(pts[name])
            best = (f"{'< ' if front[-1][2] else ''}{fmt_error(front[-1][1])} ({fmt_seconds(front[-1][0])})"
                    if front else "-")
            cells = [scene, name] + [fmt_time_cell(time_to_reach(pts[name], t)) for t in targets] + [best]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --- charts -------------------------------------------------------------------------------------

def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def draw_scene(ax, scene, series, ref_noise=None, targets=TARGETS, labels=True):
    """Relative RMSE (reference noise subtracted) against wall time on log-log axes. `series`:
    {engine name: [(seconds, error, label)]}: each engine's points as markers, its lower
    envelope as a line; the targets dotted, the reference's own noise dashed."""
    markers = "os^vDP*X"
    for k, (name, pts) in enumerate(series.items()):
        # (seconds, error, label[, floor]): an error below its floor is drawn at the floor.
        pts = [(p[0], max(p[1], p[3] if len(p) > 3 and p[3] else 0.0), p[2]) for p in pts
               if p[0] and p[1] is not None and math.isfinite(p[1])]
        pts = [p for p in pts if p[1] > 0]
        if not pts:
            continue
        colour = "tab:blue" if name.startswith("cycles") else f"C{(k % 9) + 1}"
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=markers[k % len(markers)], s=18, alpha=0.7,
                   color=colour)
        env = lower_envelope([(p[0], p[1]) for p in pts])
        ax.plot([p[0] for p in env], [p[1] for p in env], label=name, lw=1.4, color=colour)
        if labels:
            for t, e, lab in pts:
                if lab:
                    ax.annotate(lab, (t, e), textcoords="offset points", xytext=(3, 2), fontsize=5.5, color=colour)
    for t in targets:
        ax.axhline(t, color="grey", lw=0.6, ls=":")
    if ref_noise:
        ax.axhline(ref_noise, color="black", lw=0.8, ls="--", label=f"reference noise {fmt_error(ref_noise)}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.25)
    ax.set_title(scene, fontsize=9)


def plot_scene(path, scene, series, ref_noise=None):
    """One chart (draw_scene) as a PNG. Returns the path, or a text saying why it was skipped."""
    try:
        plt = _pyplot()
    except Exception as e:  # noqa: BLE001
        return f"skipped: matplotlib is not available ({e.__class__.__name__})"
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    draw_scene(ax, scene, series, ref_noise)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("relative RMSE, reference noise subtracted")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)


def plot_grid(path, scenes, columns=4):
    """Every scene's chart side by side. `scenes`: {scene: (series, ref_noise)}."""
    try:
        plt = _pyplot()
    except Exception as e:  # noqa: BLE001
        return f"skipped: matplotlib is not available ({e.__class__.__name__})"
    rows = max(1, math.ceil(len(scenes) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 2.9 * rows), squeeze=False)
    for ax, (scene, (series, noise)) in zip(axes.ravel(), scenes.items()):
        draw_scene(ax, scene, series, noise, labels=False)
    for ax in axes.ravel()[len(scenes):]:
        ax.axis("off")
    handles = {}
    for ax in axes.ravel():
        for h, n in zip(*ax.get_legend_handles_labels()):
            if not n.startswith("reference noise"):
                handles.setdefault(n, h)
    fig.legend(list(handles.values()), list(handles), loc="lower right", fontsize=8)
    fig.supxlabel("wall time [s]")
    fig.supylabel("relative RMSE against converged Cycles (its noise subtracted)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path)
