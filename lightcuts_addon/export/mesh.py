"""Triangles of every visible mesh-like object instance, in world space."""
from dataclasses import dataclass, field

import numpy as np

from .materials import MaterialTable

MESH_TYPES = {'MESH', 'CURVE', 'SURFACE', 'META', 'FONT', 'CURVES', 'POINTCLOUD'}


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
    materials: list = field(default_factory=list)  # materials.MaterialInfo per material
    material_names: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    objects: int = 0

    @property
    def triangle_count(self):
        return len(self.triangles)


def _local_arrays(obj):
    """(verts, tris, corner normals, uvs, material slot per tri) of one evaluated object in local space."""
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
        slots = [s.material for s in obj.material_slots] if obj.material_slots else [None]
        return verts.reshape(nv, 3), tris.reshape(nt, 3), normals, uvs, mat_idx, slots
    finally:
        obj.to_mesh_clear()


def export_meshes(depsgraph):
    """Every mesh-like instance of the evaluated depsgraph (instances, modifiers and
    render visibility already applied by Blender)."""
    table = MaterialTable()
    parts = []
    cache = {}
    offset = 0
    objects = 0
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type not in MESH_TYPES:
            continue
        vis_cam = bool(obj.visible_camera)
        vis_shadow = bool(obj.visible_shadow)
        if not vis_cam and not vis_shadow:
            continue
        # Instances of one object share its evaluated geometry: convert it once.
        key = (obj.name_full, obj.data.as_pointer() if obj.data is not None else 0)
        local = cache.get(key)
        if local is None:
            local = _local_arrays(obj)
            cache[key] = local
        verts, tris, normals, uvs, mat_idx, slots = local
        if len(tris) == 0:
            continue
        objects += 1
        m = np.array(inst.matrix_world, dtype=np.float64)
        wverts = (verts.astype(np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)
        # Normals transform by the inverse transpose; a mirrored transform keeps them outward.
        nmat = np.linalg.inv(m[:3, :3]).T
        wn = normals.reshape(-1, 3).astype(np.float64) @ nmat.T
        wn /= np.maximum(np.linalg.norm(wn, axis=1, keepdims=True), 1e-30)
        slot_to_global = np.array([table.index(s) for s in slots], np.int32)
        gmat = slot_to_global[np.clip(mat_idx, 0, len(slots) - 1)]
        parts.append((wverts, tris + offset, wn.reshape(-1, 3, 3).astype(np.float32), uvs, gmat, vis_cam, vis_shadow,
                      bool(obj.visible_diffuse)))
        offset += len(wverts)
    if not parts:
        z3 = np.zeros((0, 3), np.float32)
        return MeshExport(z3, np.zeros((0, 3), np.int32), np.zeros((0, 3, 3), np.float32),
                          np.zeros((0, 3, 2), np.float32), np.zeros(0, np.int32), table.albedo(), table.emission(),
                          table.kinds(), table.params(),
                          np.zeros(0, bool), np.zeros(0, bool), np.zeros(0, bool), table.infos, table.names,
                          sorted(set(table.warnings)), 0)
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
        materials=table.infos,
        material_names=table.names,
        warnings=sorted(set(table.warnings)),
        objects=objects,
    )
