"""The render passes the engine writes, and which of them a view layer asks for."""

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
    """{pass name: (channels, chanid, type)} of every pass this view layer wants written."""
    out = {"Combined": (4, "RGBA", 'COLOR')}
    if view_layer.use_pass_z:
        out["Depth"] = (1, "Z", 'VALUE')
    if view_layer.use_pass_normal:
        out["Normal"] = (3, "XYZ", 'VECTOR')
    if view_layer.use_pass_diffuse_color:
        out["DiffCol"] = (3, "RGB", 'COLOR')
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
