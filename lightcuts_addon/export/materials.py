"""Materials -> what the engine shades with: a BSDF kind with its parameters (the core's
`material_params` layout), a base colour (constant or an image texture on the UV map),
and emission (colour x strength, constant or textured).

Principled BSDF (diffuse + GGX specular, metallic), Glossy BSDF (GGX, isotropic) and Diffuse BSDF
reflect; Emission and the Principled BSDF's emission emit. Anything else gets a grey
diffuse fallback and a warning that names the material."""
import math
from dataclasses import dataclass, field

import numpy as np

from .. import compat
from . import normals as normals_mod
from . import opacity as opacity_mod
from .textures import image_texture

FALLBACK_ALBEDO = (0.8, 0.8, 0.8)  # Blender's default surface colour

#: Material kinds of the core (core/src/python/input.rs): 0 diffuse, 1 principled, 2 glossy.
DIFFUSE, PRINCIPLED, GLOSSY = 0, 1, 2
#: Columns of `material_params`; columns 0-2 are the base colour for every kind.
N_PARAMS = 11
#: The Glossy BSDF node: `ShaderNodeBsdfAnisotropic` since Blender 4.0 (`nodes.new('ShaderNodeBsdfGlossy')`
#: returns one), `ShaderNodeBsdfGlossy` before and in files saved by older versions.
GLOSSY_NODES = {'ShaderNodeBsdfGlossy', 'ShaderNodeBsdfAnisotropic'}


def output_link(ntree, socket_name, output_type='ShaderNodeOutputMaterial'):
    """The node linked to `socket_name` ('Surface', 'Volume', 'Displacement') of the active
    output node (as Cycles picks it: active, for All or Cycles), through reroutes, or None."""
    outputs = [n for n in ntree.nodes if n.bl_idname == output_type]
    if not outputs:
        return None
    active = [n for n in outputs if n.is_active_output and n.target in {'ALL', 'CYCLES'}]
    out = (active or [n for n in outputs if n.target in {'ALL', 'CYCLES'}] or outputs)[0]
    sock = out.inputs.get(socket_name)
    if sock is None or not sock.is_linked:
        return None
    return _through_reroutes(sock.links[0].from_node)


def _output_surface_shader(ntree):
    """The shader linked to the active Material Output's Surface, for Cycles-like engines."""
    return output_link(ntree, 'Surface')


def _through_reroutes(node):
    while node.bl_idname == 'NodeReroute' and node.inputs[0].is_linked:
        node = node.inputs[0].links[0].from_node
    return node


@dataclass
class MaterialInfo:
    kind: int = DIFFUSE
    params: tuple = ()  # material_params row (base colour first), for PRINCIPLED / GLOSSY
    albedo: tuple = FALLBACK_ALBEDO  # the diffuse colour (DiffCol): base colour x (1 - metallic)
    albedo_texture: object = None  # textures.Texture or None
    emission: tuple = (0.0, 0.0, 0.0)  # radiance = colour x strength (before texture)
    emission_texture: object = None
    #: The BSDF's weight and what the rest of the surface is (see-through or holdout), opacity.py.
    opacity: object = field(default_factory=opacity_mod.Opacity)
    pass_index: int = 0  # the material's pass index (IndexMA pass)
    normal: object = None  # normals.NormalChain of the BSDF's Normal input (normal map, bump), or None
    warnings: list = field(default_factory=list)

    @property
    def emits(self):
        return max(self.emission) > 0.0


def _finite_colour(rgb):
    """Non-finite channels (NaN, infinite) as 0, per channel: what Cycles renders (a NaN red
    channel leaves green and blue)."""
    return tuple(float(c) if math.isfinite(c) else 0.0 for c in rgb)


def _colour_input(mat, sock, info, what):
    """(constant rgb, texture or None) of a colour socket: unlinked, or an Image Texture
    (directly or through a reroute) on the active UV map."""
    rgb = _finite_colour(sock.default_value[:3])
    if not sock.is_linked:
        return rgb, None
    node = _through_reroutes(sock.links[0].from_node)
    if node.bl_idname == 'ShaderNodeTexImage':
        vec = node.inputs['Vector']
        if vec.is_linked:
            src = _through_reroutes(vec.links[0].from_node)
            uv_ok = (src.bl_idname == 'ShaderNodeUVMap' and not src.uv_map) or (
                src.bl_idname == 'ShaderNodeTexCoord' and vec.links[0].from_socket.name == 'UV')
            if not uv_ok:
                info.warnings.append(f"material '{mat.name}': {what} texture coordinates other than the active "
                                     f"UV map are not supported, using the UV map")
        tex, warn = image_texture(node)
        if warn:
            info.warnings.append(f"material '{mat.name}': {warn}")
        if tex is None:
            return rgb, None
        return (1.0, 1.0, 1.0), tex
    info.warnings.append(f"material '{mat.name}': {what} linked to '{node.bl_idname}' is not supported, "
                         f"using its default colour")
    return rgb, None


def _scalar_input(mat, node, name, info, default=0.0):
    """The socket's value; a NaN or infinite value counts as `default`, with a warning."""
    sock = compat.node_input(node, name)
    if sock.is_linked:
        info.warnings.append(f"material '{mat.name}': linked {name} is not supported, using its value")
    v = float(sock.default_value)
    if not math.isfinite(v):
        info.warnings.append(f"material '{mat.name}': {name} is {v}, using {default}")
        return default
    return v


def material_info(mat):
    """MaterialInfo for one Blender material (or None: Blender's default grey)."""
    info = MaterialInfo()
    if mat is None:
        return info
    info.pass_index = int(mat.pass_index)
    ntree = compat.shader_tree(mat)
    if ntree is None:
        info.albedo = tuple(mat.diffuse_color[:3])
        return info
    node = _output_surface_shader(ntree)
    if node is None:
        info.albedo = (0.0, 0.0, 0.0)  # nothing on Surface: Cycles renders black
        if output_link(ntree, 'Volume') is not None:
            # A volume-only material: Cycles renders no surface, rays pass it (the volume itself
            # is named by unsupported.py).
            info.opacity = opacity_mod.Opacity(0.0)
        return info
    node, info.opacity = opacity_mod.resolve(mat, node, info.warnings)
    if node is None:  # a Transparent BSDF or a Holdout alone
        info.albedo = (0.0, 0.0, 0.0)
        return info
    kind = node.bl_idname
    if kind == 'ShaderNodeBsdfPrincipled' or kind == 'ShaderNodeBsdfDiffuse' or kind in GLOSSY_NODES:
        info.normal = normals_mod.normal_chain(mat, node, info.warnings)
    if kind == 'ShaderNodeBsdfPrincipled':
        base, info.albedo_texture = _colour_input(mat, node.inputs['Base Color'], info, "Base Color")
        value = lambda name: _scalar_input(mat, node, name, info)  # noqa: E731
        metallic, roughness = value('Metallic'), value('Roughness')
        tint = _finite_colour(node.inputs['Specular Tint'].default_value[:3])
        # IOR 0 (or below): Cycles renders a Fresnel of 1, a mirror; keep the IOR positive.
        ior = max(_scalar_input(mat, node, 'IOR', info, 1.5), MIN_IOR)
        info.kind = PRINCIPLED
        info.params = (*base, metallic, roughness, value('Specular IOR Level'), ior, *tint,
                       1.0 if node.distribution == 'MULTI_GGX' else 0.0)
        info.albedo = tuple(c * (1.0 - metallic) for c in base)
        alpha, alpha_tex = opacity_mod.factor_input(mat, node.inputs['Alpha'], info.warnings, "Alpha")
        if alpha_tex is not None and info.opacity.texture is not None:
            info.warnings.append(f"material '{mat.name}': a textured Alpha inside a textured Mix Shader is not "
                                 f"supported, using the Mix Shader's factor")
        info.opacity = info.opacity.times(alpha, alpha_tex)
        unsupported = [n for n in ('Transmission Weight', 'Coat Weight', 'Sheen Weight', 'Subsurface Weight')
                       if n in node.inputs and (node.inputs[n].is_linked or node.inputs[n].default_value > 0.0)]
        if unsupported:
            info.warnings.append(f"material '{mat.name}': {', '.join(unsupported)} not simulated")
        for name, what in (('Anisotropic', "anisotropic specular is approximated as isotropic GGX"),
                           ('Diffuse Roughness', "diffuse roughness is approximated as Lambertian"),
                           ('Thin Film Thickness', "thin film not simulated")):
            sock = node.inputs.get(name)
            if sock is not None and (sock.is_linked or sock.default_value > 0.0):
                info.warnings.append(f"material '{mat.name}': {what}")
        strength = compat.node_input(node, 'Emission Strength')
        if strength.is_linked:
            info.warnings.append(f"material '{mat.name}': linked Emission Strength is not supported, using its value")
        st = _emission_strength(mat, strength, info)
        if st > 0.0:
            col, info.emission_texture = _colour_input(mat, compat.node_input(node, 'Emission Color'), info,
                                                       "Emission Color")
            info.emission = _saturate(mat, tuple(c * st for c in col), info)
    elif kind == 'ShaderNodeBsdfDiffuse':
        info.albedo, info.albedo_texture = _colour_input(mat, node.inputs['Color'], info, "Color")
        if node.inputs['Roughness'].is_linked or node.inputs['Roughness'].default_value > 0.0:
            info.warnings.append(f"material '{mat.name}': diffuse roughness is approximated as Lambertian")
    elif kind in GLOSSY_NODES:
        col, info.albedo_texture = _colour_input(mat, node.inputs['Color'], info, "Color")
        if node.distribution not in {'GGX', 'MULTI_GGX'}:
            info.warnings.append(f"material '{mat.name}': {node.distribution} distribution is approximated by GGX")
        aniso = node.inputs.get('Anisotropy')
        if aniso is not None and (aniso.is_linked or abs(aniso.default_value) > 0.0):
            info.warnings.append(f"material '{mat.name}': glossy anisotropy is approximated as isotropic GGX")
        info.kind = GLOSSY
        info.params = (*col, _scalar_input(mat, node, 'Roughness', info),
                       1.0 if node.distribution == 'MULTI_GGX' else 0.0) + (0.0,) * 6
        info.albedo = (0.0, 0.0, 0.0)
    elif kind == 'ShaderNodeEmission':
        info.albedo = (0.0, 0.0, 0.0)
        strength = node.inputs['Strength']
        if strength.is_linked:
            info.warnings.append(f"material '{mat.name}': linked emission Strength is not supported, using its value")
        col, info.emission_texture = _colour_input(mat, node.inputs['Color'], info, "emission Color")
        info.emission = _saturate(mat, tuple(c * _emission_strength(mat, strength, info) for c in col), info)
    else:
        info.warnings.append(f"material '{mat.name}': shader '{kind}' is not supported, "
                             f"using grey {FALLBACK_ALBEDO[0]}")
    # Cycles' emission sampling (Front, Back, None) chooses only how the light is sampled: the
    # surface emits on both sides whatever it says (a side that is not sampled is still found
    # by BSDF rays), so the emission is kept two-sided here.
    if info.emits and not info.opacity.opaque:
        info.warnings.append(f"material '{mat.name}': its emission lights the scene unweighted by its alpha "
                             f"(what the camera sees of it is weighted)")
    return info


#: Smallest IOR passed to the core (a Fresnel reflectance of 1 - 4e-4 at normal incidence).
MIN_IOR = 1e-4
#: Largest emitted radiance per channel: emission that would overflow float32 once multiplied
#: by areas and summed over thousands of lights is saturated here (and said so).
MAX_RADIANCE = 1e25


def _emission_strength(mat, sock, info):
    v = float(sock.default_value)
    if not math.isfinite(v) or v < 0.0:
        info.warnings.append(f"material '{mat.name}': emission strength {v} is not a non-negative number: "
                             f"the material emits no light")
        return 0.0
    return v


def _saturate(mat, rgb, info):
    if max(rgb) > MAX_RADIANCE:
        info.warnings.append(f"material '{mat.name}': emission {max(rgb):.3g} W/(m^2 sr) saturated at "
                             f"{MAX_RADIANCE:.0e} (float32 range)")
        return tuple(min(c, MAX_RADIANCE) for c in rgb)
    return rgb


class MaterialTable:
    """Deduplicated materials of a render, in first-use order."""

    def __init__(self):
        self._index = {}
        self.infos = []
        self.names = []
        self.warnings = []

    def index(self, mat):
        key = mat.name_full if mat is not None else None
        i = self._index.get(key)
        if i is None:
            info = material_info(mat)
            self.warnings.extend(info.warnings)
            i = len(self.infos)
            self._index[key] = i
            self.infos.append(info)
            self.names.append(key or "<none>")
        return i

    def albedo(self):
        if not self.infos:
            return np.zeros((0, 3), np.float32)
        return np.clip(np.array([m.albedo for m in self.infos], np.float32), 0.0, 1.0)

    def kinds(self):
        return np.array([m.kind for m in self.infos], np.uint8)

    def params(self):
        """(M, N_PARAMS) float32 rows of the core's material_params (zeros for diffuse)."""
        out = np.zeros((len(self.infos), N_PARAMS), np.float32)
        for i, m in enumerate(self.infos):
            if m.params:
                out[i, :len(m.params)] = m.params
        return out

    def emission(self):
        if not self.infos:
            return np.zeros((0, 3), np.float32)
        return np.maximum(np.array([m.emission for m in self.infos], np.float32), 0.0)
