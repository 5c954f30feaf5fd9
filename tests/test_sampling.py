"""The samplers (lightcuts_addon/sampling.py, a plain numpy module loaded by path) and the
surface interaction (surface.py with the core's `surface_hits`, from the installed add-on)."""
import importlib.util
import pathlib
import types

import numpy as np
import pytest

ADDON = pathlib.Path(__file__).resolve().parent.parent / "lightcuts_addon"


def _load(name):
    spec = importlib.util.spec_from_file_location(f"lc_{name}", ADDON / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


S = _load("sampling")


def test_stratified_offsets_one_per_stratum_and_deterministic():
    assert np.array_equal(S.stratified_offsets(1, 0), [[0.5, 0.5]])
    o = S.stratified_offsets(16, 3)
    cells = np.floor(o * 4).astype(int)
    assert len({tuple(c) for c in cells}) == 16
    assert np.array_equal(o, S.stratified_offsets(16, 3)) and not np.array_equal(o, S.stratified_offsets(16, 4))
    o5 = S.stratified_offsets(5, 0)  # a 3x2 grid, filled row by row
    assert o5.shape == (5, 2) and ((o5 >= 0) & (o5 < 1)).all()


def test_stratified_square_and_jittered_grid_fill_their_cells():
    rng = np.random.default_rng(1)
    u = S.stratified_square(64, rng)
    cells = np.floor(u * 8).astype(int)
    assert len({tuple(c) for c in cells}) == 64
    g = S.jittered_grid(10, np.random.default_rng(2), 5)  # 5 x 2
    assert len({tuple(c) for c in np.floor(g * [5, 2]).astype(int)}) == 10


def test_concentric_disk_is_uniform_on_the_disk():
    d = S.concentric_disk(np.random.default_rng(3).random((200_000, 2)))
    r2 = (d ** 2).sum(1)
    assert r2.max() <= 1.0 + 1e-12
    assert r2.mean() == pytest.approx(0.5, abs=3e-3)  # E[r^2] = 1/2 for area-uniform points
    assert np.abs(d.mean(0)).max() < 5e-3


def test_directions():
    rng = np.random.default_rng(4)
    f = S.fibonacci_sphere(4096)
    assert np.allclose(np.linalg.norm(f, axis=1), 1) and np.abs(f.mean(0)).max() < 1e-3
    s = S.sphere_directions(rng.random((200_000, 2)))
    assert np.allclose(np.linalg.norm(s, axis=1), 1) and np.abs(s.mean(0)).max() < 5e-3
    n = np.tile(np.array([[0.0, 0.6, 0.8]]), (200_000, 1))
    c = S.cosine_directions(n, rng.random((200_000, 2)))
    cos = (c * n).sum(1)
    assert cos.min() >= -1e-12 and cos.mean() == pytest.approx(2.0 / 3.0, abs=3e-3)  # E[cos] under cos/pi
    axis = np.array([0.0, 0.0, -1.0])
    a = 0.3
    k = S.cone_directions(axis, a, 10_000, rng)
    cos = k @ axis
    assert cos.min() >= np.cos(a) - 1e-9
    assert cos.mean() == pytest.approx((1 + np.cos(a)) / 2, abs=2e-4)  # uniform in solid angle


def test_r2_is_well_spread():
    p = S.r2(1024, np.zeros(2))
    assert ((p >= 0) & (p < 1)).all()
    # Low discrepancy: every cell of a 16x16 grid gets 4 +- 2 points (random would not).
    counts = np.bincount((np.floor(p[:, 0] * 16) * 16 + np.floor(p[:, 1] * 16)).astype(int), minlength=256)
    assert counts.min() >= 2 and counts.max() <= 6


@pytest.mark.parametrize("n", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0.3, -0.4, 0.866), (1e-9, 0, -1.0)])
def test_orthonormal_frames(n):
    n = np.array([n], np.float64)
    n /= np.linalg.norm(n)
    t, b = S.orthonormal_frames(n)
    for x, y in ((t, b), (t, n), (b, n)):
        assert abs(float((x * y).sum())) < 1e-12
    assert np.allclose(np.cross(t, b), n)


def _mesh(corner_normals):
    """One triangle in the z = 0 plane (winding normal +z), one diffuse material."""
    return types.SimpleNamespace(
        vertices=np.float32([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), triangles=np.int32([[0, 1, 2]]),
        corner_normals=np.float32([corner_normals]), uvs=np.zeros((1, 3, 2), np.float32),
        material=np.int32([0]), albedo=np.float32([[0.5, 0.5, 0.5]]), emission=np.zeros((1, 3), np.float32),
        materials=[types.SimpleNamespace(albedo_texture=None, emission_texture=None, kind=0)],
        material_kind=np.uint8([0]), material_params=np.zeros((1, 11), np.float32))


def test_surface_normals_face_the_ray_and_stay_on_the_geometric_side(addon):
    SURF = addon.surface
    down = np.array([[0.0, 0.0, -1.0]])
    bary = (np.array([0.2], np.float32), np.array([0.2], np.float32))
    s = SURF.hit_surface(_mesh([[0, 0, 1]] * 3), np.array([0]), *bary, down)
    assert np.allclose(s.geom_normal, [[0, 0, 1]]) and np.allclose(s.normal, [[0, 0, 1]]) and s.front.all()
    up = -down
    s = SURF.hit_surface(_mesh([[0, 0, 1]] * 3), np.array([0]), *bary, up)  # seen from below: both flip
    assert np.allclose(s.geom_normal, [[0, 0, -1]]) and np.allclose(s.normal, [[0, 0, -1]]) and not s.front.any()
    # Smooth normals twisted below the surface (a flipped custom normal): the shading normal
    # would light the surface from inside, so the geometric one replaces it, for eye rays and
    # photons alike (they share this function).
    twisted = [[0.9, 0, -0.436], [0.9, 0, -0.436], [0.9, 0, -0.436]]
    s = SURF.hit_surface(_mesh(twisted), np.array([0]), *bary, down)
    assert np.allclose(s.normal, s.geom_normal)
    tilted = [[0.3, 0, 0.954]] * 3  # ordinary smoothing is kept
    s = SURF.hit_surface(_mesh(tilted), np.array([0]), *bary, down)
    assert np.allclose(s.normal, np.array(tilted[0]) / np.linalg.norm(tilted[0]), atol=1e-6)
    albedo, base = SURF.reflectance(_mesh(tilted), s)
    assert np.allclose(albedo, 0.5) and base is None
    assert SURF.material_arrays(_mesh(tilted), s, down) is None  # all diffuse


def test_surface_hits_lie_where_embree_says_and_bad_triangles_are_refused(addon):
    """Rays traced by Embree against random triangles: the core's hit point is o + t d (Embree's
    own distance), the geometric normal faces the ray and is the triangle's, the shading normal
    is on its side; a triangle index out of range is a ValueError that names it."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    import lightcuts_core
    rng = np.random.default_rng(5)
    nt = 64
    verts = rng.uniform(-1, 1, (nt * 3, 3)).astype(np.float32)
    verts[:, 2] += np.repeat(rng.uniform(-3, 3, nt), 3).astype(np.float32)
    tris = np.arange(nt * 3, dtype=np.int32).reshape(nt, 3)
    cn = rng.normal(size=(nt, 3, 3)).astype(np.float32)
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, verts, tris)
    n = 4000
    o = np.column_stack([rng.uniform(-1, 1, (n, 2)), np.full(n, 10.0)]).astype(np.float32)
    d = np.tile(np.float32([0, 0, -1]), (n, 1)) + rng.normal(0, 0.05, (n, 3)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[: n // 2] *= -1.0  # half from below
    o[: n // 2, 2] = -10.0
    r = scene.run(o, d, dists=np.full(n, 100.0, np.float32), query='INTERSECT', output=1)
    hit = np.asarray(r['primID']) >= 0
    assert hit.sum() > 500
    prim = np.asarray(r['primID'])[hit].astype(np.int64)
    pos, ng, ns, front, flip, uv = lightcuts_core.surface_hits(
        verts, tris, cn, prim, np.asarray(r['u'])[hit], np.asarray(r['v'])[hit], d[hit])
    assert uv is None
    along = o[hit].astype(np.float64) + np.asarray(r['tfar'])[hit, None] * d[hit]
    assert np.abs(pos - along).max() < 1e-4
    tv = verts[tris[prim]].astype(np.float64)
    wn = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    wn /= np.linalg.norm(wn, axis=1, keepdims=True)
    assert np.allclose(np.abs(np.sum(ng * wn, 1)), 1.0, atol=1e-9)
    assert (np.sum(ng * d[hit], 1) < 0).all() and (np.sum(ns * ng, 1) > 0).all()
    assert np.array_equal(flip, np.sum(wn * d[hit], 1) > 0)
    assert np.allclose(np.linalg.norm(ns, axis=1), 1.0)
    with pytest.raises(ValueError, match=f"triangle {nt} is not one of the mesh's {nt} triangles"):
        lightcuts_core.surface_hits(verts, tris, cn, np.array([0, nt]), np.zeros(2, np.float32),
                                    np.zeros(2, np.float32), d[:2])
