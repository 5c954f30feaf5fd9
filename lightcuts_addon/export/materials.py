"""Materials -> diffuse albedo. Principled BSDF and Diffuse BSDF with constant colours;
anything else gets a grey fallback and a warning that names the material."""
import numpy as np

FALLBACK_ALBEDO = (0.8, 0.8, 0.8)  # Blender's default surface colour


def _output_surface_shader(ntree):
    """The shader linked to the active Material Output's Surface, for Cycles-like engines."""
    outputs = [n for n in ntree.nodes if n.bl_idname == 'ShaderNodeOutputMaterial']
    if not outputs:
        return None
    active = [n for n in outputs if n.is_active_output and n.target in {'ALL', 'CYCLES'}]
    out = (active or [n for n in outputs if n.target in {'ALL', 'CYCLES'}] or outputs)[0]
    sock = out.inputs.get('Surface')
    if sock is None or not sock.is_linked:
        return None
    node = sock.links[0].from_node
    # Reroutes are transparent.
    while node.bl_idname == 'NodeReroute' and node.inputs[0].is_linked:
        node = node.inputs[0].links[0].from_node
    return node


def material_albedo(mat):
    """(albedo rgb tuple, warning text or None) for one Blender material (or None)."""
    if mat is None:
        return FALLBACK_ALBEDO, None
    ntree = mat.node_tree
    if ntree is None:
        # A material without nodes: Blender's viewport colour is what Cycles uses too.
        return tuple(mat.diffuse_color[:3]), None
    node = _output_surface_shader(ntree)
    if node is None:
        return (0.0, 0.0, 0.0), None  # nothing on Surface: Cycles renders black
    if node.bl_idname == 'ShaderNodeBsdfPrincipled':
        sock = node.inputs['Base Color']
        rgb = tuple(sock.default_value[:3])
        warn = None
        metallic = node.inputs['Metallic']
        if sock.is_linked:
            warn = f"material '{mat.name}': textured Base Color is not supported yet, using its default colour"
        elif metallic.is_linked or metallic.default_value > 0.0:
            warn = f"material '{mat.name}': metallic and specular parts are approximated as diffuse"
        return rgb, warn
    if node.bl_idname == 'ShaderNodeBsdfDiffuse':
        sock = node.inputs['Color']
        warn = None
        if sock.is_linked:
            warn = f"material '{mat.name}': textured Color is not supported yet, using its default colour"
        return tuple(sock.default_value[:3]), warn
    return FALLBACK_ALBEDO, (
        f"material '{mat.name}': shader '{node.bl_idname}' is not supported, using grey {FALLBACK_ALBEDO[0]}"
    )


class MaterialTable:
    """Deduplicated materials of a render, in first-use order."""

    def __init__(self):
        self._index = {}
        self.albedo = []
        self.names = []
        self.warnings = []

    def index(self, mat):
        key = mat.name_full if mat is not None else None
        i = self._index.get(key)
        if i is None:
            rgb, warn = material_albedo(mat)
            if warn:
                self.warnings.append(warn)
            i = len(self.albedo)
            self._index[key] = i
            self.albedo.append(rgb)
            self.names.append(key or "<none>")
        return i

    def array(self):
        if not self.albedo:
            return np.zeros((0, 3), np.float32)
        return np.clip(np.array(self.albedo, dtype=np.float32), 0.0, 1.0)
