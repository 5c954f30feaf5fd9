"""The arithmetic of bench/convergence.py on synthetic numbers: the lower envelope, the time to
reach an error (log-log interpolation), bounds and ratios, the table cells, the per-pixel
speckle test and the run grid. No renders."""
import importlib.util
import math
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ana = _load("convergence_analysis")
bench = _load("convergence")


def power_law(c, slope, times):
    return [(t, c * t ** slope) for t in times]


def test_lower_envelope_drops_points_a_faster_one_beats():
    pts = [(4.0, 0.05), (1.0, 0.2), (2.0, 0.25), (8.0, 0.05), (16.0, 0.01), (3.0, float("nan")), (None, 0.1)]
    assert ana.lower_envelope(pts) == [(1.0, 0.2), (4.0, 0.05), (16.0, 0.01)]


def test_time_to_reach_is_exact_on_a_power_law():
    # e = 0.4 t^-1/2 (Monte Carlo): e = 0.05 at t = 64, e = 0.02 at t = 400, between measured points.
    pts = power_law(0.4, -0.5, [1, 4, 16, 100, 1000])
    for target, t_exact in ((0.05, 64.0), (0.02, 400.0), (0.1, 16.0)):
        t, kind, best = ana.time_to_reach(pts, target)
        assert kind == ana.INTERPOLATED
        assert t == pytest.approx(t_exact, rel=1e-12)
        assert best == pts[-1]


def test_time_to_reach_interpolates_in_log_log_between_unlike_points():
    pts = [(1.0, 0.10), (10.0, 0.01)]
    t, kind, _ = ana.time_to_reach(pts, 0.03)
    # log-linear: t = 10^(log10(0.1/0.03) / log10(0.1/0.01)) = 10^0.5229
    assert t == pytest.approx(10 ** math.log10(0.1 / 0.03), rel=1e-12)
    assert kind == ana.INTERPOLATED
    # Not the linear interpolation in time (7.0 s) nor in error.
    assert abs(t - 7.0) > 3


def test_time_to_reach_bounds_and_missing_data():
    plateau = [(1.0, 0.07), (3.0, 0.069), (10.0, 0.069)]
    t, kind, best = ana.time_to_reach(plateau, 0.02)
    assert (t, kind, best) == (None, ana.NOT_REACHED, (3.0, 0.069))
    t, kind, _ = ana.time_to_reach(plateau, 0.10)
    assert (t, kind) == (1.0, ana.AT_MOST)
    assert ana.time_to_reach([], 0.1)[1] == ana.NO_DATA
    # An error measured as 0 (below the reference's noise) counts as reached at that point.
    assert ana.time_to_reach([(1.0, 0.2), (5.0, 0.0)], 0.01)[:2] == (5.0, ana.INTERPOLATED)


def test_errors_below_the_reference_noise_are_unresolved():
    # Floors (half the reference's noise) of 3%: 0.5% and 0% measured mean "below 3%".
    pts = [(1.0, 0.2, 0.03), (4.0, 0.005, 0.03), (16.0, 0.0, 0.03)]
    assert ana.lower_envelope(pts) == [(1.0, 0.2), (4.0, 0.03)]
    t, kind, best = ana.time_to_reach(pts, 0.05)      # above the floor: reached, interpolated to the floor
    assert kind == ana.INTERPOLATED and 1.0 < t < 4.0
    t, kind, best = ana.time_to_reach(pts, 0.01)      # below it: nothing can be said
    assert (t, kind, best) == (None, ana.UNRESOLVED, (4.0, 0.03))
    assert ana.fmt_time_cell((t, kind, best)) == "unresolved (< 3.0% at 4.00 s)"
    assert ana.time_ratio((2.0, ana.INTERPOLATED, None), (t, kind, best)) == (None, None)
    # A resolved plateau is still "not reached".
    assert ana.time_to_reach([(1.0, 0.2, 0.001), (4.0, 0.05, 0.001)], 0.01)[1] == ana.NOT_REACHED


def test_error_at_time():
    pts = power_law(0.4, -0.5, [1, 4, 16])
    assert ana.error_at_time(pts, 4.0) == pytest.approx(0.2)
    assert ana.error_at_time(pts, 9.0) == pytest.approx(0.4 / 3)
    assert ana.error_at_time(pts, 0.5) is None and ana.error_at_time(pts, 20) is None


def test_time_ratio_and_its_bounds():
    i, A, N = ana.INTERPOLATED, ana.AT_MOST, ana.NOT_REACHED
    assert ana.time_ratio((30.0, i, None), (3.0, i, None)) == (pytest.approx(10.0), "=")
    # Cycles never got there within 100 s, Lightcuts did in 4 s: Cycles needs more than 25x.
    assert ana.time_ratio((None, N, (100.0, 0.03)), (4.0, i, None)) == (pytest.approx(25.0), ">")
    # Lightcuts plateaued (its longest run 8 s), Cycles needed 2 s: ratio below 0.25.
    assert ana.time_ratio((2.0, i, None), (None, N, (8.0, 0.07))) == (pytest.approx(0.25), "<")
    assert ana.time_ratio((6.0, i, None), (0.5, A, None)) == (pytest.approx(12.0), ">=")
    assert ana.time_ratio((0.2, A, None), (1.0, i, None)) == (pytest.approx(0.2), "<=")
    assert ana.time_ratio((None, N, (1, 1)), (None, N, (1, 1))) == (None, None)
    assert ana.time_ratio((None, ana.NO_DATA, None), (1.0, i, None)) == (None, None)


def test_target_table_cells():
    scene_points = {
        # Lightcuts: a fast plateau at 6%; the reference integrator: slower, also 6%. Cycles: 1/sqrt(t).
        "plateau": {"lightcuts": [(0.5, 0.07), (1.0, 0.061)], "reference": [(2.0, 0.06)],
                    "cycles": power_law(0.2, -0.5, [0.25, 1, 4, 16, 64])},
        "points": {"lightcuts": [(1.0, 0.012), (4.0, 0.004)], "cycles": power_law(0.5, -0.5, [1, 4, 16, 100])},
    }
    table = ana.markdown_target_table(scene_points, ["lightcuts", "reference"], ["cycles"],
                                      {"plateau": "1.0% / 0.9%", "points": 0.02})
    lines = table.splitlines()
    assert lines[0].startswith("| scene | ref. noise | LC 10% | Cycles 10% | ratio | LC 5% |")
    plateau = [c.strip() for c in lines[2].split("|")[1:-1]]
    # 10%: Lightcuts' fastest run is below it already; Cycles at t = (0.2/0.1)^2 = 4 s: ratio >= 8.
    assert plateau[:5] == ["plateau", "1.0% / 0.9%", "<= 0.50 s", "4.00 s", "≥ 8"]
    # 5%: Lightcuts' best of both integrators is 6.0%: not reached; Cycles at 16 s; ratio < 16 / 2.
    assert plateau[5:8] == ["not reached (best 6.0%)", "16 s", "< 8"]
    points = [c.strip() for c in lines[3].split("|")[1:-1]]
    assert points[1] == "2.0%"
    # 1%: Lightcuts interpolated between (1, 1.2%) and (4, 0.4%); Cycles needs t = 2500 > its 100 s.
    t1 = 4 ** (math.log(1.2) / math.log(3))
    assert points[-3:] == [ana.fmt_seconds(t1), "not reached (best 5.0%)", f"> {100 / t1:.0f}"]
    detail = ana.markdown_engine_table(scene_points, ["lightcuts", "reference", "cycles"])
    assert "| plateau | reference | <= 2.00 s | not reached (best 6.0%) |" in detail
    assert "| points | reference |" not in detail  # no data: no row


def test_speckles_count_only_pixels_where_cycles_is_converged():
    rng = np.random.default_rng(3)
    ref = np.full((20, 30, 3), 0.5)
    # other - ref with variance 9 var_ref (8x fewer samples): var_ref = 0.02^2 / 9 per channel, and the
    # channel mean of three independent channels has a third of that.
    other = ref + rng.normal(0, 0.02, ref.shape)
    sigma = ana.pixel_noise_sigma(ref, other, 512, 64)
    assert np.median(sigma) == pytest.approx(0.02 / 3 / math.sqrt(3), rel=0.25)
    img = ref.copy()
    img[2, 3] = 1.6       # 3.2x: a speckle
    img[5, 5] = 1.4       # 2.8x: not one
    img[10, 10] = 2.0     # 4x, but Cycles is not converged there:
    sigma[10, 10] = 0.2   # 40% noise
    img[15, 20] = 1.0
    ref2 = ref.copy()
    ref2[15, 20] = 1e-4   # a black pixel of the reference: no 3x
    count, frac, conv = ana.speckles(img, ref2, sigma)
    assert count == 1
    assert frac == pytest.approx(1 / 600)
    assert conv == pytest.approx(598 / 600)


def test_grid_truth_and_predicted_time():
    g = bench.grid(samples=(1, 4), error_ratio=(0.1, 0.02))
    assert g == [{"samples": 1, "error_ratio": 0.1}, {"samples": 1, "error_ratio": 0.02},
                 {"samples": 4, "error_ratio": 0.1}, {"samples": 4, "error_ratio": 0.02}]
    assert bench.truth_of("LIGHTCUTS", {"samples": 1}) == "point"
    # A run without `samples` renders the add-on's default, 128 samples: the box truth.
    assert bench.DEFAULT_SAMPLES == 128 and bench.truth_of("LIGHTCUTS", {}) == "box"
    assert bench.truth_of("LIGHTCUTS", {"samples": 16}) == "box"
    assert bench.truth_of("CYCLES", {"samples": 1, "filter": "box"}) == "box"
    assert bench.truth_of("CYCLES", {"samples": 64, "filter": "point"}) == "point"
    import json
    done = [dict(config="lc", status="ok", wall_s=2.0, settings=json.dumps({"samples": 4, "error_ratio": 0.02})),
            dict(config="lc", status="ok", wall_s=9.0, settings=json.dumps({"samples": 4, "error_ratio": 0.005}))]
    assert bench.predicted_seconds(done, "lc", {"samples": 16, "error_ratio": 0.02}) == pytest.approx(8.0)
    # Two runs: a fixed part and a part per sample (Cycles syncing 10,000 lights: 9.5 s at 1 sample, 13.5 s at 4).
    cy = [dict(config="cy", status="ok", wall_s=t, settings=json.dumps({"samples": n}))
          for n, t in ((1, 9.5), (4, 13.5))]
    assert bench.predicted_seconds(cy, "cy", {"samples": 16}) == pytest.approx(13.5 + 12 * 4 / 3)
    assert bench.predicted_seconds(done, "lc", {"samples": 16, "error_ratio": 0.1}) is None
    assert bench.predicted_seconds(done, "other", {"samples": 16, "error_ratio": 0.02}) is None
    # Every engine configuration names a known engine and runs something.
    for c in bench.CONFIGS:
        assert c.engine in ("LIGHTCUTS", "CYCLES") and c.runs
