"""Drawing the newest viewport image with Blender's `gpu` module (main thread, inside
`RenderEngine.view_draw`).

The image is scene-linear RGBA. `bind_display_space_shader` binds Blender's image shader; the
viewport's colour buffer is scene-linear and Blender applies the scene's view transform, look,
exposure and display device to it when it composites the region, as it does for Cycles. A coarse
image is drawn magnified to the region (each of its pixels `pixel_size` screen pixels)."""
import gpu
from gpu_extras.batch import batch_for_shader

_QUAD = ((0, 0), (1, 0), (1, 1), (0, 1))
_TRIS = ((0, 1, 2), (2, 3, 0))


class Display:
    """The texture of the last frame drawn (uploaded again only when the frame changes)."""

    def __init__(self):
        self._frame = None
        self._texture = None

    def _upload(self, frame):
        data = gpu.types.Buffer('FLOAT', frame.rgba.size, frame.rgba.ravel())
        self._texture = gpu.types.GPUTexture((frame.width, frame.height), format='RGBA16F', data=data)
        self._frame = frame

    def draw(self, engine, scene, frame):
        if frame is None:
            return
        if frame is not self._frame:
            self._upload(frame)
        w, h = frame.width * frame.pixel_size, frame.height * frame.pixel_size
        gpu.state.blend_set('ALPHA_PREMULT')
        engine.bind_display_space_shader(scene)
        shader = gpu.shader.from_builtin('IMAGE')
        shader.uniform_sampler("image", self._texture)
        batch = batch_for_shader(shader, 'TRIS', {"pos": tuple((x * w, y * h) for x, y in _QUAD), "texCoord": _QUAD},
                                 indices=_TRIS)
        batch.draw(shader)
        engine.unbind_display_space_shader()
        gpu.state.blend_set('NONE')

    def free(self):
        self._texture = None
        self._frame = None
