"""Image metrics against a reference (pure numpy; images are (h, w, 3) linear RGB, top row
first), and the correction for the reference's own noise."""
import numpy as np

MEAN_TOLERANCE = 0.01  # |relative error of the image mean| above this is reported as a mismatch


def rmse(img, ref):
    """Root mean square of the difference over every pixel and RGB channel."""
    d = np.asarray(img, np.float64) - np.asarray(ref, np.float64)
    return float(np.sqrt(np.mean(d * d)))


def relative_rmse(img, ref):
    """RMSE divided by the mean of the reference (scale-free)."""
    m = float(np.mean(ref))
    return rmse(img, ref) / m if m > 0 else float("nan")


def relative_mean_error(img, ref):
    """Signed relative error of the image mean: (mean(img) - mean(ref)) / mean(ref). A light
    10% too bright shows as about +0.1; noise averages out."""
    m = float(np.mean(ref))
    return (float(np.mean(img)) - m) / m if m > 0 else float("nan")


def relative_mean_abs_error(img, ref):
    """Mean absolute difference over the mean of the reference (per pixel and channel)."""
    m = float(np.mean(ref))
    return float(np.mean(np.abs(np.asarray(img, np.float64) - ref))) / m if m > 0 else float("nan")


def p99_relative_error(img, ref):
    """99th percentile of the per-pixel relative error of the channel mean; pixels darker than
    1% of the image mean are measured against that floor (as bench/common.py)."""
    a, b = np.asarray(img, np.float64).mean(-1), np.asarray(ref, np.float64).mean(-1)
    floor = max(0.01 * float(b.mean()), 1e-12)
    return float(np.percentile(np.abs(a - b) / np.maximum(b, floor), 99))


def flip_available():
    try:
        import flip_evaluator  # noqa: F401
        return True
    except Exception:  # noqa: BLE001 (missing wheel or broken binary: FLIP is skipped)
        return False


def flip_hdr(img, ref):
    """HDR-FLIP (Andersson et al. 2021, the `flip-evaluator` package) on linear values:
    (mean FLIP, error map (h, w, 3) in [0, 1] with the magma colour map), or (None, None)
    when flip_evaluator is not available. HDR-FLIP tone-maps both images itself (ACES, at
    exposures chosen from the reference's range) and takes the largest LDR-FLIP over them;
    67 pixels per degree (its default viewing condition)."""
    try:
        import flip_evaluator
    except Exception:  # noqa: BLE001
        return None, None
    ref32 = np.ascontiguousarray(np.maximum(ref, 0.0), np.float32)
    img32 = np.ascontiguousarray(np.maximum(img, 0.0), np.float32)
    if not np.any(ref32 > 0):
        # HDR-FLIP picks exposures from the reference; an all-black reference has none.
        same = bool(np.allclose(ref32, img32))
        return (0.0 if same else 1.0), np.zeros(ref32.shape, np.float32)
    err_map, mean, _params = flip_evaluator.evaluate(ref32, img32, "HDR", applyMagma=True)
    return float(mean), np.asarray(err_map, np.float32)


def image_metrics(img, ref, with_flip=True):
    m = {
        "rmse": rmse(img, ref),
        "relative_rmse": relative_rmse(img, ref),
        "relative_mean_error": relative_mean_error(img, ref),
        "relative_mean_abs_error": relative_mean_abs_error(img, ref),
        "p99_relative_error": p99_relative_error(img, ref),
        "flip": None,
    }
    if with_flip:
        m["flip"] = flip_hdr(img, ref)[0]
    m["mean_matches"] = bool(abs(m["relative_mean_error"]) <= MEAN_TOLERANCE)
    return m

def reference_noise_variance(ref, other, ref_samples, other_samples):
    """Per-pixel-and-channel noise variance of a Monte Carlo reference rendered with
    `ref_samples`, estimated from a second render of another seed with `other_samples`
    (NOTES.md, "Measuring against Cycles honestly"): the two are independent with variances
    proportional to 1/spp, so E[(other - ref)^2] = var_ref (1 + N/M) and
    var_ref = mse(other, ref) / (N/M + 1)."""
    d = np.asarray(other, np.float64) - np.asarray(ref, np.float64)
    return float(np.mean(d * d)) / (float(ref_samples) / float(other_samples) + 1.0)


def relative_rmse_corrected(img, ref, ref_variance):
    """Relative RMSE of `img` against a noisy reference with its noise variance taken out:
    E[(img - ref)^2] = err^2 + var_ref for an `img` independent of the reference's noise.
    Clamped at 0 (an image closer than the reference's noise measures as 0)."""
    m = float(np.mean(ref))
    d = np.asarray(img, np.float64) - np.asarray(ref, np.float64)
    return float(np.sqrt(max(float(np.mean(d * d)) - ref_variance, 0.0))) / m if m > 0 else float("nan")
