"""The one exception a render fails with. Its message is for the user: it names the object,
material, image or light at fault and says what to change. The engine reports it as an
error (Blender then writes no frame) and never lets any exception escape `render()`:
an exception escaping a RenderEngine makes Blender 5.0 crash while it writes an EXR."""


class RenderError(Exception):
    pass


def core_module():
    """The native core, or a RenderError that says why it cannot be loaded."""
    try:
        import lightcuts_core
    except ImportError as e:
        raise RenderError(
            f"the native core (lightcuts_core) cannot be loaded: {e}. The extension's wheel needs Linux "
            "x86-64 with glibc 2.28 or later and Python 3.11+; reinstall the extension zip built for this "
            "platform") from e
    return lightcuts_core
