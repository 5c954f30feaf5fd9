"""What a baked world map depends on, as the key of its cache (export/world.py bakes it).

The key holds the world's node graph, node groups included (recursively: an edit inside a group
is a different world), every image it reads (file path, size and modification time, packed data,
generated or painted pixels, colour space) and the scene's working colour space. The frame is in
the key only when the world is animated (an action or drivers on the world, its node tree or a
group it uses, or an image sequence or movie): an unchanged world is baked once for a whole
animation."""
import hashlib
import os

from .colour import working_space

#: Node properties that do not change what a graph renders.
_SKIP = {"rna_type", "location", "width", "height", "dimensions", "select", "name", "label", "location_absolute",
         "warning_propagation", "show_options", "show_preview", "show_texture", "hide", "color", "use_custom_color",
         "parent", "inputs", "outputs", "internal_links", "bl_idname", "bl_label", "bl_description", "bl_icon",
         "bl_static_type", "bl_width_default", "bl_width_min", "bl_width_max", "bl_height_default",
         "bl_height_min", "bl_height_max", "is_active_output"}


def _abspath(path, library=None):
    import bpy
    return bpy.path.abspath(path, library=library) if path else ""


def image_fingerprint(img):
    """Everything of an image that changes the pixels a shader reads."""
    out = {"name": img.name, "source": img.source, "colorspace": img.colorspace_settings.name,
           "alpha_mode": getattr(img, "alpha_mode", ""), "size": list(img.size)}
    if img.packed_file is not None:
        out["packed"] = hashlib.sha256(bytes(img.packed_file.data)).hexdigest()
    elif img.source in {'FILE', 'SEQUENCE', 'MOVIE', 'TILED'}:
        path = _abspath(img.filepath, img.library)
        out["file"] = path
        try:
            st = os.stat(path)
            out["stat"] = [st.st_size, st.st_mtime_ns]
        except OSError:
            out["stat"] = None
    if img.source == 'GENERATED':
        out["generated"] = [img.generated_type, list(img.generated_color), img.generated_width,
                            img.generated_height, bool(img.use_generated_float)]
    if img.source == 'GENERATED' or img.is_dirty:
        # Painted or generated pixels live only in memory: hash them.
        import numpy as np
        a = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(a)
        out["pixels"] = hashlib.sha256(a.tobytes()).hexdigest()
    return out


def _value(v, groups, images):
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    rna = getattr(v, "bl_rna", None)
    if rna is not None and rna.identifier == "Image":
        images.append(v)
        return ["image", v.name]
    if rna is not None and rna.identifier.endswith("NodeTree"):
        groups.append(v)
        return ["group", v.name]
    if hasattr(v, "__len__") and not isinstance(v, str):
        try:
            return [float(x) for x in v]
        except (TypeError, ValueError):
            pass
    return str(v)


def tree_fingerprint(ntree, groups, images):
    """A node graph as JSON-able data; node groups and images it uses are appended to
    `groups` / `images` (fingerprinted by the caller, each once)."""
    nodes = []
    for node in sorted(ntree.nodes, key=lambda n: n.name):
        props = {}
        for p in node.bl_rna.properties:
            if p.identifier in _SKIP:
                continue
            try:
                props[p.identifier] = _value(getattr(node, p.identifier), groups, images)
            except AttributeError:
                continue
        if node.bl_idname in {'ShaderNodeTexImage', 'ShaderNodeTexEnvironment'} and node.image is not None:
            iu = getattr(node, "image_user", None)
            if iu is not None:
                props["image_user"] = [iu.frame_duration, iu.frame_start, iu.frame_offset, iu.use_cyclic,
                                       iu.use_auto_refresh]
        # Socket values: inputs, and outputs too (RGB and Value nodes keep their value there).
        sockets = []
        for side, socks in (("in", node.inputs), ("out", node.outputs)):
            for s in socks:
                dv = getattr(s, "default_value", None)
                sockets.append([side, s.identifier, _value(dv, groups, images) if dv is not None else None,
                                s.is_linked])
        nodes.append([node.name, node.bl_idname, props, sockets])
    links = sorted([k.from_node.name, k.from_socket.identifier, k.to_node.name, k.to_socket.identifier,
                    bool(getattr(k, "is_muted", False))] for k in ntree.links)
    return [nodes, links]


def _animated(idblock):
    ad = getattr(idblock, "animation_data", None)
    return ad is not None and (ad.action is not None or len(ad.drivers) > 0 or len(ad.nla_tracks) > 0)


def world_fingerprint(world):
    """(fingerprint data, animated) of a world with a node graph."""
    trees, seen, images, data = [world.node_tree], set(), [], []
    animated = _animated(world)
    while trees:
        t = trees.pop()
        if t is None or t.name_full in seen:
            continue
        seen.add(t.name_full)
        animated = animated or _animated(t)
        groups = []
        data.append([t.name_full, tree_fingerprint(t, groups, images)])
        trees.extend(groups)
    imgs = {}
    for img in images:
        if img.name_full not in imgs:
            imgs[img.name_full] = image_fingerprint(img)
            animated = animated or img.source in {'SEQUENCE', 'MOVIE'}
    return [sorted(data, key=lambda d: d[0]), imgs], animated


def world_cache_key(world, frame, *params):
    """The cache key of `world`'s baked map at `frame` with the bake's `params`."""
    import json

    import bpy
    data, animated = world_fingerprint(world)
    blob = json.dumps([data, frame if animated else None, working_space(), list(params), bpy.app.version_string],
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]
