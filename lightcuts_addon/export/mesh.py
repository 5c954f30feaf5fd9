"""Triangles of every visible mesh-like object instance, in world space."""
from dataclasses import dataclass, field

import numpy as np

from ..sampling import orthonormal_frames
from .materials import MaterialTable
from .normals import loop_tangents

MESH_TYPES = {'MESH', 'CURVE', 'SURFACE', 'META', 'FONT', 'CURVES', 'POINTCLOUD'}

#: Geometry farther than this from the origin is not rendered (float32 ray tracing is hopeless there).
MAX_COORDINATE = 1e12


@dataclass
class MeshExport:
    vertices: np.ndarray  # (V, 3) float32 world space
    triangles: np.ndarray  # (T, 3) int32 into vertices
    corner_normals: np.ndarray  # (T, 3, 3) float32 world space, unit (smooth/flat/custom as Blender)
    uvs: np.ndarray  # (T, 3, 2) float32 (zeros when the mesh has no UV map)
    material: np.ndarray  # (T,) int32 into albedo / emission / materials
    albedo: np.ndarray  # (M, 3) float32
    emission: np.ndarray  # (M, 3) float32 radiance (before any emission texture)
    material_kind: np.ndarray  # (M,) uint8 core material kind (materials.DIFFUSE/PRINCIPLED/GLOSSY)
    material_params: np.ndarray  # (M, N_PARAMS) float32 core material parameters
    visible_camera: np.ndarray  # (T,) bool
    casts_shadow: np.ndarray  # (T,) bool
    lights_diffuse: np.ndarray  # (T,) bool: the object's emission lights diffuse surfaces
    object_index: np.ndarray = None  # (T,) int32 into object_names: the object of each triangle
    object_names: list = field(default_factory=list)
    holdout: np.ndarray = None  # (T,) bool: the object is a holdout (Object > Visibility > Mask, or its collection)
    pass_index: np.ndarray = None  # (T,) float32 the object's pass index (IndexOB pass)
    #: (T, 3, 3) float32 MikkTSpace tangent and bitangent (sign x normal x tangent) per corner, world
    #: space, in the corner normal's scale (normal maps: shading_normals.py); None when no material
    #: has a normal map, zeros on objects that need none.
    corner_tangents: np.ndarray = None
    corner_bitangents: np.ndarray = None
    materials: list = field(default_factory=list)  # materials.MaterialInfo per material
    material_names: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    objects: int = 0

    @property
    def triangle_count(self):
        return len(self.triangles)


def _mesh_arrays(obj, tangents=False, warnings=None):
    """(verts, tris, corner normals, uvs, material slot per tri, corner tangent frames or None)
    of an evaluated mesh-like object (mesh, curve, surface, metaball, text) in local space.
    `tangents`: also the MikkTSpace (tangent, bitangent) per corner, (T, 3, 2, 3)."""
    mesh = obj.to_mesh()
    try:
        mesh.calc_loop_triangles()
        nv, nt = len(mesh.vertices), len(mesh.loop_triangles)
        verts = np.empty(nv * 3, np.float32)
        mesh.vertices.foreach_get('co', verts)
        tris = np.empty(nt * 3, np.int32)
        mesh.loop_triangles.foreach_get('vertices', tris)
        loops = np.empty(nt * 3, np.int32)
        mesh.loop_triangles.foreach_get('loops', loops)
        cn = np.empty(len(mesh.loops) * 3, np.float32)
        mesh.corner_normals.foreach_get('vector', cn)
        normals = cn.reshape(-1, 3)[loops].reshape(nt, 3, 3)
        mat_idx = np.empty(nt, np.int32)
        mesh.loop_triangles.foreach_get('material_index', mat_idx)
        uv_layer = mesh.uv_layers.active
        if uv_layer is not None and len(mesh.loops):
            uv = np.empty(len(mesh.loops) * 2, np.float32)
            uv_layer.uv.foreach_get('vector', uv)
            uvs = uv.reshape(-1, 2)[loops].reshape(nt, 3, 2)
        else:
            uvs = np.zeros((nt, 3, 2), np.float32)
        frames = None
        if tangents and uv_layer is not None and nt:
            try:
                tan, sign = loop_tangents(mesh, uv_layer.name)
                cnl = cn.reshape(-1, 3)
                bit = sign[:, None] * np.cross(cnl, tan)
                frames = np.stack([tan[loops], bit[loops]], 1).reshape(nt, 3, 2, 3)
            except RuntimeError as e:
                warnings.append(f"object '{obj.name}': no tangents for its normal map ({e}), the map is ignored")
        elif tangents:
            warnings.append(f"object '{obj.name}': its normal map needs a UV map, the map is ignored")
        return verts.reshape(nv, 3), tris.reshape(nt, 3), normals, uvs, mat_idx, frames
    finally:
        obj.to_mesh_clear()


def _attribute(data, name, n, width, default):
    """Attribute `name` of a point cloud or curves data-block as (n, width) float32, or `default`."""
    a = data.attributes.get(name)
    if a is None or len(a.data) != n:
        return np.full((n, width), default, np.float32) if width > 1 else np.full(n, default, np.float32)
    buf = np.empty(n * width, np.float32)
    a.data.foreach_get('vector' if width == 3 else 'value', buf)
    return buf.reshape(n, width) if width > 1 else buf


def _icosphere():
    """Unit icosphere (one subdivision of the icosahedron: 42 vertices, 80 triangles)."""
    t = (1.0 + 5 ** 0.5) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, np.float64) / np.linalg.norm(p) for p in v]
    mid = {}

    def middle(a, b):
        key = (min(a, b), max(a, b))
        if key not in mid:
            m = verts[a] + verts[b]
            verts.append(m / np.linalg.norm(m))
            mid[key] = len(verts) - 1
        return mid[key]

    faces = []
    for a, b, c in f:
        ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
        faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    return np.array(verts), np.array(faces, np.int32)


_SPHERE = None


def _pointcloud_arrays(obj):
    """Points as small spheres of their radius (Cycles renders point clouds as spheres)."""
    global _SPHERE
    if _SPHERE is None:
        _SPHERE = _icosphere()
    sv, sf = _SPHERE
    data = obj.data
    n = len(data.points)
    pos = _attribute(data, "position", n, 3, 0.0).astype(np.float64)
    rad = _attribute(data, "radius", n, 1, 0.01).astype(np.float64)
    mat = np.clip(_attribute(data, "material_index", n, 1, 0).astype(np.int32), 0, None) \
        if data.attributes.get("material_index") is not None else np.zeros(n, np.int32)
    verts = (pos[:, None, :] + rad[:, None, None] * sv[None]).reshape(-1, 3)
    tris = (sf[None] + (np.arange(n) * len(sv))[:, None, None]).reshape(-1, 3)
    normals = np.broadcast_to(sv[sf][None], (n,) + sf.shape + (3,)).reshape(-1, 3, 3)
    return (verts.astype(np.float32), tris.astype(np.int32), normals.astype(np.float32),
            np.zeros((len(tris), 3, 2), np.float32), np.repeat(mat, len(sf)), None)


#: Sides of the tube a hair curve becomes.
TUBE_SIDES = 6
#: Radius of hair curves without a radius attribute (Cycles renders them at 0.005, checked).
HAIR_RADIUS = 0.005


def _curves_arrays(obj):
    """Hair curves as thin tubes of `TUBE_SIDES` sides following the curve's points and radius
    (Cycles renders them as round curves; a polyline tube is close at render resolution)."""
    data = obj.data
    n = len(data.points)
    pos = _attribute(data, "position", n, 3, 0.0).astype(np.float64)
    rad = _attribute(data, "radius", n, 1, HAIR_RADIUS).astype(np.float64)
    offsets = np.empty(len(data.curves) + 1, np.int32)
    data.curve_offset_data.foreach_get('value', offsets)
    # Tangent per point: central differences within each curve (one-sided at its ends).
    curve_of = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    nxt = np.minimum(np.arange(n) + 1, offsets[curve_of + 1] - 1)
    prv = np.maximum(np.arange(n) - 1, offsets[curve_of])
    tan = pos[nxt] - pos[prv]
    tlen = np.linalg.norm(tan, axis=1, keepdims=True)
    tan = np.where(tlen > 0, tan / np.maximum(tlen, 1e-300), np.array([0.0, 0.0, 1.0]))
    t1, t2 = orthonormal_frames(tan)
    ang = 2.0 * np.pi * np.arange(TUBE_SIDES) / TUBE_SIDES
    ring = np.cos(ang)[None, :, None] * t1[:, None] + np.sin(ang)[None, :, None] * t2[:, None]  # (n, S, 3)
    verts = (pos[:, None] + rad[:, None, None] * ring).reshape(-1, 3)
    normals_v = ring.reshape(-1, 3)
    # Quads between consecutive points of a curve: point i and i+1 when both are in one curve.
    seg = np.flatnonzero(curve_of[:-1] == curve_of[1:]) if n > 1 else np.zeros(0, np.int64)
    k = np.arange(TUBE_SIDES)
    a = seg[:, None] * TUBE_SIDES + k[None]
    b = seg[:, None] * TUBE_SIDES + (k[None] + 1) % TUBE_SIDES
    c, d = a + TUBE_SIDES, b + TUBE_SIDES
    tris = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)], 1).reshape(-1, 3)
    return (verts.astype(np.float32), tris.astype(np.int32), normals_v[tris].astype(np.float32),
            np.zeros((len(tris), 3, 2), np.float32), np.zeros(len(tris), np.int32), None)


def _local_arrays(obj, tangents=False, warnings=None):
    """(verts, tris, corner normals, uvs, material slot per tri, tangent frames or None) of one
    evaluated object, in local space. Raises RuntimeError when Blender cannot give its geometry."""
    if obj.type == 'POINTCLOUD':
        return _pointcloud_arrays(obj)
    if obj.type == 'CURVES':
        return _curves_arrays(obj)
    return _mesh_arrays(obj, tangents, warnings)


def _material_slots(obj):
    return [s.material for s in obj.material_slots] if obj.material_slots else [None]


def _normal_matrix(m3):
    """The matrix that maps normals under `m3`: the cofactor matrix, which equals
    det(m3) inv(m3)^T where m3 is invertible and stays defined where it is not (an object
    scaled to 0 along one axis still renders, flattened, as in Cycles). The sign of det is
    taken out so that normals keep pointing out of the surface under mirroring."""
    c0, c1, c2 = m3[:, 0], m3[:, 1], m3[:, 2]
    cof = np.column_stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)])
    det = float(np.dot(c0, np.cross(c1, c2)))
    return cof * (-1.0 if det < 0 else 1.0), det


def forget_objects(cache, names):
    """Drop the geometry of the objects `names` from an `export_meshes` cache (their geometry changed)."""
    for key in [k for k in cache if k[0] in names]:
        del cache[key]


def export_meshes(depsgraph, cache=None):
    """Every mesh-like instance of the evaluated depsgraph (instances, modifiers and
    render visibility already applied by Blender).

    `cache`: a dict kept by the caller between exports of one scene (the viewport): an object's
    local geometry is converted once and reused until `forget_objects` drops it; its materials
    are read again every time.

    Robust to what users can build: objects whose geometry cannot be read, non-finite
    transforms or vertices (their faces are dropped, with one warning naming the object),
    transforms scaled to 0 (rendered flattened, as Cycles does), mirrored transforms (the
    winding is reversed so that geometric and shading normals agree)."""
    table = MaterialTable()
    view_layer = depsgraph.view_layer
    #: View Layer > Override > Material replaces every material, as in Cycles.
    override = getattr(view_layer, "material_override", None)
    holdout_collections = layer_collections_with(view_layer, "holdout")
    parts = []
    cache = {} if cache is None else cache
    offset = 0
    objects = 0
    warnings = []
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type not in MESH_TYPES:
            continue
        if not inst.show_self:
            continue  # an instancer with Show Emitter / Show Instancer for Render off
        vis_cam = bool(obj.visible_camera)
        vis_shadow = bool(obj.visible_shadow)
        if not vis_cam and not vis_shadow and not obj.visible_diffuse:
            continue  # seen by no ray at all (an emitter hidden from camera and shadows still lights)
        m = np.array(inst.matrix_world, dtype=np.float64)
        if not np.isfinite(m).all():
            warnings.append(f"object '{obj.name}': its transform is not finite (NaN or infinite location, "
                            f"rotation or scale), not rendered")
            continue
        # Instances of one object share its evaluated geometry: convert it once.
        key = (obj.name_full, obj.data.as_pointer() if obj.data is not None else 0)
        # Material slots are read every time: a cached geometry must not keep data-blocks that a
        # later evaluation of the scene frees.
        slots = _material_slots(obj)
        if override is not None:
            slots = [override] * len(slots)
        slot_to_global = np.array([table.index(s) for s in slots], np.int32)
        needs_tangents = any(table.infos[i].normal is not None and table.infos[i].normal.needs_tangents
                             for i in slot_to_global)
        cached = cache.get(key)
        if cached is None or (needs_tangents and cached[0] is not None and cached[0][5] is None):
            # (Read again when a material now needs the tangents the cached geometry lacks.)
            read_warnings = []
            try:
                local = _local_arrays(obj, needs_tangents, read_warnings)
            except RuntimeError as e:
                read_warnings.append(f"object '{obj.name}' ({obj.type.lower()}): its geometry cannot be read ({e}), "
                                     f"not rendered")
                local = None
            if local is not None:
                local = _drop_non_finite(obj, local, read_warnings)
            cache[key] = (local, read_warnings)
        local, read_warnings = cache[key]
        warnings += read_warnings
        if local is None:
            continue
        verts, tris, normals, uvs, mat_idx, frames = local
        if len(tris) == 0:
            continue
        nmat, det = _normal_matrix(m[:3, :3])
        if abs(det) <= 1e-12 * max(np.abs(m[:3, :3]).max(), 1e-300) ** 3 and np.abs(nmat).max() > 0:
            warnings.append(f"object '{obj.name}': scaled to zero along an axis, rendered flattened and lit "
                            f"(Cycles renders such a surface black: its normals are undefined there)")
        wv = verts.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        far = ~(np.abs(wv) <= MAX_COORDINATE).all(1)  # also NaN
        if far.any():
            # Blender clamps an infinite location to the largest float; float32 ray tracing breaks
            # down long before: faces out there are dropped (Cycles shows nothing of them either).
            drop = far[tris].any(1)
            warnings.append(f"object '{obj.name}': {int(drop.sum())} face(s) lie more than {MAX_COORDINATE:.0e} units "
                            f"from the origin, not rendered")
            wv[far] = 0.0
            tris, normals, uvs, mat_idx = tris[~drop], normals[~drop], uvs[~drop], mat_idx[~drop]
            frames = None if frames is None else frames[~drop]
            if len(tris) == 0:
                continue
        wverts = wv.astype(np.float32)
        if det < 0.0:
            # A mirrored transform flips the winding: restore it (Cycles does the same), so that
            # the winding-based geometric normal and the transformed corner normals agree.
            tris = tris[:, [0, 2, 1]]
            normals = normals[:, [0, 2, 1]]
            uvs = uvs[:, [0, 2, 1]]
            frames = None if frames is None else frames[:, [0, 2, 1]]
        wn = normals.reshape(-1, 3).astype(np.float64) @ nmat.T
        wlen = np.maximum(np.linalg.norm(wn, axis=1, keepdims=True), 1e-30)
        wn /= wlen
        wframes = None
        if frames is not None:
            # Tangent and bitangent through the normal matrix, in the normal's scale: Cycles builds the
            # mapped normal in object space and transforms it as a normal.
            wframes = (frames.reshape(-1, 2, 3).astype(np.float64) @ nmat.T) / wlen[:, None, :]
            wframes = wframes.reshape(-1, 3, 2, 3).astype(np.float32)
        objects += 1
        gmat = slot_to_global[np.clip(mat_idx, 0, len(slots) - 1)]
        holdout = _is_holdout(obj, view_layer, holdout_collections)
        parts.append((wverts, tris + offset, wn.reshape(-1, 3, 3).astype(np.float32), uvs, gmat, vis_cam, vis_shadow,
                      bool(obj.visible_diffuse), obj.name, holdout, float(obj.pass_index), wframes))
        offset += len(wverts)
    warnings = sorted(set(table.warnings)) + list(dict.fromkeys(warnings))  # once per object, not per instance
    names = {}
    if not parts:
        z3 = np.zeros((0, 3), np.float32)
        none = np.zeros(0, bool)
        return MeshExport(z3, np.zeros((0, 3), np.int32), np.zeros((0, 3, 3), np.float32),
                          np.zeros((0, 3, 2), np.float32), np.zeros(0, np.int32), table.albedo(), table.emission(),
                          table.kinds(), table.params(), none, none, none, object_index=np.zeros(0, np.int32),
                          holdout=none, pass_index=np.zeros(0, np.float32), materials=table.infos,
                          material_names=table.names, warnings=warnings, objects=0)
    return MeshExport(
        vertices=np.ascontiguousarray(np.concatenate([p[0] for p in parts])),
        triangles=np.ascontiguousarray(np.concatenate([p[1] for p in parts])),
        corner_normals=np.concatenate([p[2] for p in parts]),
        uvs=np.concatenate([p[3] for p in parts]),
        material=np.concatenate([p[4] for p in parts]),
        albedo=table.albedo(),
        emission=table.emission(),
        material_kind=table.kinds(),
        material_params=table.params(),
        visible_camera=np.concatenate([np.full(len(p[1]), p[5]) for p in parts]),
        casts_shadow=np.concatenate([np.full(len(p[1]), p[6]) for p in parts]),
        lights_diffuse=np.concatenate([np.full(len(p[1]), p[7]) for p in parts]),
        holdout=np.concatenate([np.full(len(p[1]), p[9]) for p in parts]),
        pass_index=np.concatenate([np.full(len(p[1]), p[10], np.float32) for p in parts]),
        **_tangent_arrays(parts),
        materials=table.infos,
        material_names=table.names,
        warnings=warnings,
        objects=objects,
        object_index=np.concatenate([np.full(len(p[1]), names.setdefault(p[8], len(names)), np.int32)
                                     for p in parts]),
        object_names=list(names),
    )


def layer_collections_with(view_layer, flag):
    """Whether any layer collection of the view layer has `flag` ('holdout', 'indirect_only') set."""
    stack = [view_layer.layer_collection] if view_layer is not None else []
    while stack:
        lc = stack.pop()
        if getattr(lc, flag, False):
            return True
        stack.extend(lc.children)
    return False


def _is_holdout(obj, view_layer, collections=True):
    """Object > Visibility > Mask > Holdout, or a holdout collection of the view layer (asked of
    the original object: the evaluated one does not know its collections). `collections`: some
    layer collection is a holdout (else the per-object question is skipped)."""
    if getattr(obj, "is_holdout", False):
        return True
    if not collections:
        return False
    try:
        return bool(getattr(obj, "original", obj).holdout_get(view_layer=view_layer))
    except (AttributeError, RuntimeError, TypeError):
        return False


def _tangent_arrays(parts):
    """corner_tangents / corner_bitangents of MeshExport (None when no part has tangents)."""
    if all(p[11] is None for p in parts):
        return {}
    fr = np.concatenate([p[11] if p[11] is not None else np.zeros((len(p[1]), 3, 2, 3), np.float32)
                         for p in parts])
    return dict(corner_tangents=np.ascontiguousarray(fr[:, :, 0]), corner_bitangents=np.ascontiguousarray(fr[:, :, 1]))


def _drop_non_finite(obj, local, warnings):
    """Drop the faces that use a non-finite vertex, UV or normal (one warning per object)."""
    verts, tris, normals, uvs, mat_idx, frames = local
    bad_v = ~np.isfinite(verts).all(1)
    bad = bad_v[tris].any(1) if len(tris) else np.zeros(0, bool)
    normals = np.where(np.isfinite(normals), normals, 0.0).astype(np.float32)  # zero: falls back to geometric
    uvs = np.where(np.isfinite(uvs), uvs, 0.0).astype(np.float32)
    if bad.any():
        warnings.append(f"object '{obj.name}': {int(bad.sum())} face(s) with non-finite (NaN or infinite) vertices "
                        f"dropped")
        keep = ~bad
        verts = np.where(bad_v[:, None], 0.0, verts).astype(np.float32)
        tris, normals, uvs, mat_idx = tris[keep], normals[keep], uvs[keep], mat_idx[keep]
        frames = None if frames is None else frames[keep]
    if frames is not None:
        frames = np.where(np.isfinite(frames), frames, 0.0).astype(np.float32)
    return verts, tris, normals, uvs, mat_idx, frames
