"""Differences between the supported Blender versions (4.2 LTS .. 5.3), in one place.

Everything that reads or writes an API that changed between 4.2 and 5.x goes through here:
the exporter (export/*.py), the tools and the sample-scene generator, and the tests. Each
helper tests for the feature (an RNA property, an enum item) rather than a version number
where it can, so a point release that back-ports or renames something keeps working.

- Principled BSDF inputs: the 4.0 names ('Specular IOR Level', 'Emission Color', 'Coat Weight',
  ...) with the 3.x names as fall-backs.
- Sky Texture types: 5.0 renamed NISHITA to SINGLE_SCATTERING and added MULTIPLE_SCATTERING.
- Node trees of materials, worlds and lights: before 5.0 `use_nodes` decides whether the node
  tree is used at all; 5.0 always uses it (`use_nodes` is deprecated).
- The compositor: `scene.use_nodes` + `scene.node_tree` (Composite node) before 5.0,
  `scene.compositing_node_group` (a node group with a Group Output) from 5.0.
- Image format: 5.0 added `ImageFormatSettings.media_type`, which must be set before a
  multilayer `file_format` is valid.
- Render pass names: 5.0 renamed IndexOB and IndexMA to Object Index and Material Index.
"""
import bpy

VERSION = tuple(bpy.app.version)

# --- Principled BSDF ---------------------------------------------------------------------

#: Current (4.0+) socket name -> older names, tried in order.
_PRINCIPLED_ALIASES = {
    'Specular IOR Level': ('Specular',),
    'Emission Color': ('Emission',),
    'Transmission Weight': ('Transmission',),
    'Coat Weight': ('Clearcoat',),
    'Sheen Weight': ('Sheen',),
    'Subsurface Weight': ('Subsurface',),
}


def node_input(node, name):
    """The input socket `name` of a shader node (current name, else an older alias), or None."""
    sock = node.inputs.get(name)
    if sock is None:
        for alias in _PRINCIPLED_ALIASES.get(name, ()):
            sock = node.inputs.get(alias)
            if sock is not None:
                break
    return sock


# --- Sky Texture -------------------------------------------------------------------------

#: Each name in any supported version -> its counterparts in other versions, best first.
_SKY_ALIASES = {
    'SINGLE_SCATTERING': ('NISHITA',),
    'MULTIPLE_SCATTERING': ('NISHITA',),  # 4.x has no multiple-scattering model: nearest is Nishita
    'NISHITA': ('SINGLE_SCATTERING', 'MULTIPLE_SCATTERING'),
    'PREETHAM': ('SINGLE_SCATTERING', 'NISHITA'),  # removed in some versions: fall back to a physical sky
    'HOSEK_WILKIE': ('SINGLE_SCATTERING', 'NISHITA'),
}


def sky_types():
    """The Sky Texture types this Blender has."""
    return tuple(bpy.types.ShaderNodeTexSky.bl_rna.properties['sky_type'].enum_items.keys())


def sky_type(name):
    """`name` if this Blender has it, else its counterpart here (e.g. SINGLE_SCATTERING <-> NISHITA)."""
    have = sky_types()
    if name in have:
        return name
    for alias in _SKY_ALIASES.get(name, ()):
        if alias in have:
            return alias
    raise ValueError(f"sky type {name!r} has no counterpart in Blender {bpy.app.version_string} ({have})")


def is_physical_sky(node):
    """Nishita-style physical sky (4.x NISHITA, 5.x SINGLE/MULTIPLE_SCATTERING)."""
    return node.sky_type in {'NISHITA', 'SINGLE_SCATTERING', 'MULTIPLE_SCATTERING'}


# --- Lights ------------------------------------------------------------------------------

def light_has(light, prop):
    """Whether this Blender's lights have `prop` (exposure, normalize: 4.4+; use_temperature: 4.5+)."""
    return prop in light.bl_rna.properties


def light_exposure(light):
    """The light's exposure (stops; 4.4+), 0 where Blender has none (4.2, 4.3)."""
    return float(getattr(light, "exposure", 0.0))


def area_light_normalize(light):
    """Area light power independent of its size (the *Normalize* option, 4.4+; always on before)."""
    return bool(getattr(light, "normalize", True))


# --- Animation ---------------------------------------------------------------------------

def fcurves(idblock):
    """The F-curves animating `idblock`: `action.fcurves` before 4.4; from 4.4 layered actions keep
    them in the channel bag of the ID's action slot (`action.fcurves` is gone in 5.0)."""
    ad = getattr(idblock, "animation_data", None)
    act = ad.action if ad is not None else None
    if act is None:
        return []
    if getattr(act, "layers", None) and len(act.layers):
        slot = getattr(ad, "action_slot", None)
        return [fc for layer in act.layers for strip in layer.strips
                for bag in [strip.channelbag(slot)] if slot is not None and bag is not None for fc in bag.fcurves]
    return list(act.fcurves)


def set_interpolation(idblock, interpolation='LINEAR'):
    """Set the interpolation of every keyframe of `idblock`."""
    for fc in fcurves(idblock):
        for k in fc.keyframe_points:
            k.interpolation = interpolation


# --- Render passes -----------------------------------------------------------------------

#: Standard passes Blender 5.0 renamed (the compositor's Render Layers sockets follow the names).
_PASS_NAMES_5 = {"IndexOB": "Object Index", "IndexMA": "Material Index"}


def pass_name(name):
    """This Blender's name of a standard render pass, given its 4.x name."""
    return _PASS_NAMES_5.get(name, name) if VERSION >= (5, 0, 0) else name


# --- Node trees of materials, worlds, lights ---------------------------------------------

def shader_tree(idblock):
    """The node tree Blender renders `idblock` (material, world, light) with, or None when it
    uses its flat colour: before 5.0 a node tree with `use_nodes` off is ignored."""
    if idblock is None:
        return None
    tree = getattr(idblock, "node_tree", None)
    if tree is None:
        return None
    if VERSION < (5, 0, 0) and not getattr(idblock, "use_nodes", True):
        return None
    return tree


def ensure_shader_tree(idblock):
    """The node tree of `idblock`, creating it the way this Blender does (`use_nodes = True`
    before 5.0, where new materials and worlds start without nodes)."""
    tree = shader_tree(idblock)
    if tree is None:
        idblock.use_nodes = True
        tree = idblock.node_tree
    return tree


# --- Compositor --------------------------------------------------------------------------

def compositor_tree(scene, create=False):
    """(tree, output node) of the scene's compositor, or (None, None) when it has none.

    5.0+: `scene.compositing_node_group`, output = its Group Output node.
    4.x: `scene.node_tree` with `scene.use_nodes`, output = its Composite node."""
    if hasattr(scene, "compositing_node_group"):
        tree = scene.compositing_node_group
        if tree is None and create:
            tree = bpy.data.node_groups.new("Compositor", 'CompositorNodeTree')
            if hasattr(tree, "interface"):
                tree.interface.new_socket("Image", in_out='OUTPUT', socket_type='NodeSocketColor')
            tree.nodes.new('NodeGroupOutput')
            scene.compositing_node_group = tree
        if tree is None:
            return None, None
        out = next((n for n in tree.nodes if n.bl_idname == 'NodeGroupOutput'), None)
        return tree, out
    if create:
        scene.use_nodes = True
    tree = scene.node_tree if getattr(scene, "use_nodes", False) else None
    if tree is None:
        return None, None
    out = next((n for n in tree.nodes if n.bl_idname == 'CompositorNodeComposite'), None)
    if out is None and create:
        out = tree.nodes.new('CompositorNodeComposite')
    return tree, out


def clear_compositor(tree):
    """Remove every node but the output (Group Output in 5.x, Composite in 4.x)."""
    for n in list(tree.nodes):
        if n.bl_idname not in {'NodeGroupOutput', 'CompositorNodeComposite'}:
            tree.nodes.remove(n)


# --- Image format ------------------------------------------------------------------------

_MULTILAYER = {'OPEN_EXR_MULTILAYER'}


def set_file_format(image_settings, file_format):
    """Set `file_format`, with 5.0's `media_type` first (it decides which formats are valid)."""
    if hasattr(image_settings, "media_type"):
        image_settings.media_type = 'MULTI_LAYER_IMAGE' if file_format in _MULTILAYER else 'IMAGE'
    image_settings.file_format = file_format
