"""What a scene asks for that the engine does not simulate, named: one warning per feature and
object (or per feature, for scene-wide settings). The engine reports them with its export
warnings (`stats["warnings"]`); the comparison with Cycles lists them as *not a faithful
comparison* (`compare.cycles.scene_issues`). Both call `named_features`, so the texts agree.

Material-level approximations (a shader node the exporter replaces, anisotropy, ...) are named
by export/materials.py, once per material."""
from .. import compat
from .materials import output_link
from .mesh import layer_collections_with

#: Cycles passes (view-layer property -> pass name) the engine does not write.
_PASSES_NOT_WRITTEN = (
    ("use_pass_emit", "Emit"), ("use_pass_environment", "Env"), ("use_pass_ambient_occlusion", "AO"),
    ("use_pass_shadow", "Shadow"), ("use_pass_position", "Position"), ("use_pass_uv", "UV"),
    ("use_pass_vector", "Vector"), ("use_pass_diffuse_direct", "DiffDir"),
    ("use_pass_diffuse_indirect", "DiffInd"), ("use_pass_glossy_direct", "GlossDir"),
    ("use_pass_glossy_indirect", "GlossInd"), ("use_pass_glossy_color", "GlossCol"),
    ("use_pass_transmission_direct", "TransDir"), ("use_pass_transmission_indirect", "TransInd"),
    ("use_pass_transmission_color", "TransCol"), ("use_pass_subsurface_direct", "SubsurfaceDir"),
    ("use_pass_subsurface_indirect", "SubsurfaceInd"), ("use_pass_subsurface_color", "SubsurfaceCol"),
)
_CYCLES_PASSES_NOT_WRITTEN = (
    ("use_pass_volume_direct", "VolumeDir"), ("use_pass_volume_indirect", "VolumeInd"),
    ("use_pass_shadow_catcher", "Shadow Catcher"),
)
_CRYPTOMATTE = ("use_pass_cryptomatte_object", "use_pass_cryptomatte_material", "use_pass_cryptomatte_asset")


def _material_features(mat):
    """Features of a material's node tree that are not simulated (names)."""
    tree = compat.shader_tree(mat)
    if tree is None:
        return []
    out = []
    if output_link(tree, 'Volume') is not None:
        out.append("volume shader")
    if output_link(tree, 'Displacement') is not None:
        method = getattr(mat, "displacement_method", 'BUMP')
        out.append("displacement (as bump)" if method == 'BUMP' else "displacement")
    return out


def _light_nodes(light):
    tree = compat.shader_tree(light)
    return tree is not None and len(tree.nodes) > 2


def _linked(ob):
    ll = getattr(ob, "light_linking", None)
    if ll is None:
        return []
    out = []
    if ll.receiver_collection is not None:
        out.append("light linking")
    if ll.blocker_collection is not None:
        out.append("shadow linking")
    return out


def named_features(scene, view_layer, objects):
    """Warnings for what `scene` asks for and the engine does not simulate. `objects`: the
    objects that render (evaluated or original; each named once)."""
    out = []
    seen_mats = {}
    indirect_layers = layer_collections_with(view_layer, "indirect_only")
    for ob in objects:
        if ob.type == 'LIGHT':
            if _light_nodes(ob.data):
                out.append(f"light '{ob.name}': its shader nodes are ignored by Lightcuts")
        if ob.type == 'VOLUME':
            out.append(f"object '{ob.name}': volume object not simulated (rendered as empty space)")
        if ob.type != 'LIGHT' and getattr(ob, "is_shadow_catcher", False):  # lights' flag bits mean other things
            out.append(f"object '{ob.name}': shadow catcher not simulated (rendered as an ordinary object)")
        for what in _linked(ob):
            out.append(f"object '{ob.name}': {what} not simulated (every light lights and shadows it)")
        try:
            # Asked of the original object: the evaluated one does not know its collections.
            indirect_only = indirect_layers and getattr(ob, "original", ob).indirect_only_get(view_layer=view_layer)
        except (AttributeError, RuntimeError, TypeError):
            indirect_only = False
        if indirect_only:
            out.append(f"object '{ob.name}': indirect-only collection not simulated (rendered as visible)")
        for slot in getattr(ob, "material_slots", ()):
            mat = slot.material
            if mat is None:
                continue
            feats = seen_mats.get(mat.name_full)
            if feats is None:
                feats = seen_mats[mat.name_full] = _material_features(mat)
            for what in feats:
                out.append(f"object '{ob.name}': {what} of material '{mat.name}' not simulated")
    world = scene.world
    wtree = compat.shader_tree(world)
    if wtree is not None and output_link(wtree, 'Volume', 'ShaderNodeOutputWorld') is not None:
        out.append(f"world '{world.name}': volume not simulated")
    if scene.render.use_multiview and scene.render.views_format == 'MULTIVIEW':
        out.append("multi-view: every view is rendered with the active camera's lens and sensor (its own "
                   "camera's position)")
    if scene.render.use_motion_blur:
        out.append("motion blur not simulated (every object at the frame's time)")
    if view_layer is not None:
        if len(getattr(view_layer, "aovs", ())):
            out.append("AOV passes not written: " + ", ".join(a.name for a in view_layer.aovs))
        if len(getattr(view_layer, "lightgroups", ())):
            out.append("light group passes not written: " + ", ".join(g.name for g in view_layer.lightgroups))
        if any(getattr(view_layer, p, False) for p in _CRYPTOMATTE):
            out.append("Cryptomatte passes not written")
        names = [n for p, n in _PASSES_NOT_WRITTEN if getattr(view_layer, p, False)]
        cy = getattr(view_layer, "cycles", None)
        names += [n for p, n in _CYCLES_PASSES_NOT_WRITTEN if cy is not None and getattr(cy, p, False)]
        if names:
            out.append("passes not written: " + ", ".join(names))
    return list(dict.fromkeys(out))
