"""The render passes the engine writes, and which of them a view layer asks for."""
import numpy as np

# (name, channels, chanid, type) for the engine's own passes, gated by view_layer.lightcuts.
LC_PASSES = (
    ("LC Direct", 3, "RGB", 'COLOR', "use_pass_direct"),
    ("LC Environment", 3, "RGB", 'COLOR', "use_pass_environment"),
    ("LC Indirect", 3, "RGB", 'COLOR', "use_pass_indirect"),
    ("LC Shadow Rays", 1, "X", 'VALUE', "use_pass_shadow_rays"),
    ("LC Lights", 1, "X", 'VALUE', "use_pass_lights"),
    ("LC Cut Size", 1, "X", 'VALUE', "use_pass_cut_size"),
    # Each pixel's estimated relative error (about a 95% bound: twice the standard error over the
    # mean), and the eye samples it got (adaptive sampling).
    ("LC Error", 1, "X", 'VALUE', "use_pass_error"),
    ("LC Samples", 1, "X", 'VALUE', "use_pass_samples"),
    # Reconstruction cuts only: fractions of nodes interpolated, discarded, recursed, shadow-rayed.
    ("LC Reconstruction", 4, "RGBA", 'COLOR', "use_pass_reconstruction"),
)


def enabled_passes(view_layer):
    """{pass name: (channels, chanid, type)} of every pass this view layer wants written (names
    as Blender 4.x calls them; the engine registers and writes `compat.pass_name` of them)."""
    out = {"Combined": (4, "RGBA", 'COLOR')}
    if view_layer.use_pass_z:
        out["Depth"] = (1, "Z", 'VALUE')
    if view_layer.use_pass_normal:
        out["Normal"] = (3, "XYZ", 'VECTOR')
    if view_layer.use_pass_diffuse_color:
        out["DiffCol"] = (3, "RGB", 'COLOR')
    if getattr(view_layer, "use_pass_mist", False):
        out["Mist"] = (1, "Z", 'VALUE')
    if getattr(view_layer, "use_pass_object_index", False):
        out["IndexOB"] = (1, "X", 'VALUE')  # "Object Index" in Blender 5.0+ (compat.pass_name)
    if getattr(view_layer, "use_pass_material_index", False):
        out["IndexMA"] = (1, "X", 'VALUE')
    lc = getattr(view_layer, "lightcuts", None)
    for name, ch, chanid, typ, prop in LC_PASSES:
        if lc is None or getattr(lc, prop):
            out[name] = (ch, chanid, typ)
    return out


def pass_arrays(tile):
    """Pass name -> (n, channels) float32 array for a `pipeline.TilePasses`."""
    col = lambda a: None if a is None else a[:, None]  # noqa: E731
    return {
        "Combined": tile.combined,
        "Depth": col(tile.depth),
        "Normal": tile.normal,
        "DiffCol": tile.diffuse_color,
        "Mist": col(tile.mist),
        "IndexOB": col(tile.object_index),
        "IndexMA": col(tile.material_index),
        "LC Direct": tile.direct,
        "LC Environment": tile.environment,
        "LC Indirect": tile.indirect,
        "LC Shadow Rays": col(tile.shadow_rays),
        "LC Lights": col(tile.lights),
        "LC Cut Size": col(tile.cut_size),
        "LC Error": col(tile.error),
        "LC Samples": col(tile.samples),
        "LC Reconstruction": tile.reconstruction,
    }


#: Falloff of the Mist pass, as Cycles maps World > Mist Pass > Falloff to an exponent.
MIST_FALLOFF = {'QUADRATIC': 2.0, 'LINEAR': 1.0, 'INVERSE_QUADRATIC': 0.5}


def mist_settings(world):
    """(start, depth, falloff exponent) of the Mist pass: the world's mist settings (Blender's
    defaults without a world)."""
    ms = getattr(world, "mist_settings", None)
    if ms is None:
        return 5.0, 25.0, 2.0
    return float(ms.start), float(ms.depth), MIST_FALLOFF.get(ms.falloff, 2.0)


def mist(distance, settings):
    """Cycles' mist at camera distances: saturate((d - start) / depth) ** falloff (0 everywhere
    with a depth of 0, as Cycles' inverse depth is then 0)."""
    start, depth, falloff = settings
    m = np.clip((np.asarray(distance, np.float64) - start) * (1.0 / depth if depth > 0 else 0.0), 0.0, 1.0)
    return m ** falloff
