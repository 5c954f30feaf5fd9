"""Normal Map and Bump nodes on a BSDF's Normal input (bpy side): what each does, as a chain of
steps the pipeline applies per hit (shading_normals.py), and the MikkTSpace tangents a
tangent-space normal map needs (Blender's `Mesh.calc_tangents`, the tangents Cycles uses).

Supported: Normal Map (tangent space, an Image Texture on Color, constant Strength) and Bump (an
Image Texture's Color or Alpha on Height, constant Strength and Distance, Invert), chained through
the Bump's Normal input. Anything else on a Normal input is named and ignored."""
import math
from dataclasses import dataclass, field

import numpy as np

from .opacity import factor_texture
from .textures import image_texture


@dataclass
class NormalMapStep:
    texture: object  # textures.Texture, tangent-space normals encoded as colours (Non-Color)
    strength: float = 1.0


@dataclass
class BumpStep:
    texture: object  # textures.Texture holding the height in all three channels
    strength: float = 1.0
    distance: float = 1.0  # negative when inverted


@dataclass
class NormalChain:
    """Steps applied in order to the smooth shading normal."""
    steps: list = field(default_factory=list)

    @property
    def needs_tangents(self):
        return any(isinstance(s, NormalMapStep) for s in self.steps)


def _from(sock):
    link = sock.links[0]
    node = link.from_node
    while node.bl_idname == 'NodeReroute' and node.inputs[0].is_linked:
        link = node.inputs[0].links[0]
        node = link.from_node
    return node, link.from_socket.name


def _constant(mat, sock, warnings, what):
    if sock.is_linked:
        warnings.append(f"material '{mat.name}': linked {what} is not supported, using its value")
    v = float(sock.default_value)
    return v if math.isfinite(v) else 0.0


def _steps(mat, sock, warnings):
    if sock is None or not sock.is_linked:
        return []
    node, _out = _from(sock)
    if node.bl_idname == 'ShaderNodeNormalMap':
        if node.space != 'TANGENT':
            warnings.append(f"material '{mat.name}': {node.space.lower()}-space normal map not simulated")
            return []
        if node.uv_map:
            warnings.append(f"material '{mat.name}': the normal map's UV map '{node.uv_map}' is read as the active "
                            f"UV map")
        col = node.inputs['Color']
        if not col.is_linked or _from(col)[0].bl_idname != 'ShaderNodeTexImage':
            warnings.append(f"material '{mat.name}': a normal map without an Image Texture on Color is not "
                            f"simulated")
            return []
        tex, warn = image_texture(_from(col)[0])
        if warn:
            warnings.append(f"material '{mat.name}': {warn}")
        if tex is None:
            return []
        strength = max(_constant(mat, node.inputs['Strength'], warnings, "normal map Strength"), 0.0)
        return [NormalMapStep(tex, strength)]
    if node.bl_idname == 'ShaderNodeBump':
        inner = _steps(mat, node.inputs['Normal'], warnings)
        height = node.inputs['Height']
        if not height.is_linked:
            return inner  # a constant height has no slope
        src, out = _from(height)
        if src.bl_idname != 'ShaderNodeTexImage':
            warnings.append(f"material '{mat.name}': bump Height linked to '{src.bl_idname}' is not simulated")
            return inner
        tex, warn = factor_texture(src, out)
        if warn:
            warnings.append(f"material '{mat.name}': {warn}")
        if tex is None:
            return inner
        strength = min(max(_constant(mat, node.inputs['Strength'], warnings, "bump Strength"), 0.0), 1.0)
        distance = _constant(mat, node.inputs['Distance'], warnings, "bump Distance")
        return inner + [BumpStep(tex, strength, -distance if node.invert else distance)]
    warnings.append(f"material '{mat.name}': Normal linked to '{node.bl_idname}' is not simulated")
    return []


def normal_chain(mat, node, warnings):
    """The NormalChain of a BSDF node's Normal input, or None when it has none."""
    steps = _steps(mat, node.inputs.get('Normal'), warnings)
    return NormalChain(steps) if steps else None


def loop_tangents(mesh, uv_name):
    """(tangent (L, 3), bitangent sign (L,)) per loop of a mesh, from Blender's MikkTSpace
    (`calc_tangents`, object space). Raises RuntimeError when Blender cannot compute them."""
    mesh.calc_tangents(uvmap=uv_name)
    n = len(mesh.loops)
    t = np.empty(n * 3, np.float32)
    mesh.loops.foreach_get('tangent', t)
    s = np.empty(n, np.float32)
    mesh.loops.foreach_get('bitangent_sign', s)
    return t.reshape(n, 3), s
