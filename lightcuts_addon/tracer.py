"""Ray queries with Embree (embreex), batched and spread over all cores.

embreex's `run()` releases the GIL and is single-threaded, so a batch is split into
one slice per core and traced from a thread pool. One Embree scene per ray kind is
built once per render (camera-visible and shadow-casting triangles may differ).
"""
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def _import_embree():
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh
    return rtcore_scene.EmbreeScene, TriangleMesh


class Tracer:
    """Embree scene over a triangle subset. `threads` defaults to the CPU count."""

    #: Below this many rays a batch is traced on the calling thread.
    MIN_RAYS_PER_THREAD = 4096

    def __init__(self, vertices, triangles, threads=None, pool=None):
        self.triangle_count = len(triangles)
        self.threads = max(1, threads or os.cpu_count() or 1)
        self._pool = pool
        self._scene = None
        self._prim_map = None
        if self.triangle_count:
            EmbreeScene, TriangleMesh = _import_embree()
            self._scene = EmbreeScene()
            TriangleMesh(self._scene, np.ascontiguousarray(vertices, np.float32),
                         np.ascontiguousarray(triangles, np.int32))
            # Commit now (the first run() commits): keeps build time out of the first batch.
            self._scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32),
                            dists=np.ones(1, np.float32), query='OCCLUDED')

    @classmethod
    def subset(cls, vertices, triangles, mask, threads=None, pool=None):
        """A tracer over `triangles[mask]`; `prim_ids` from it map back to the full list."""
        idx = np.flatnonzero(mask)
        t = cls(vertices, triangles[idx], threads, pool)
        t._prim_map = idx.astype(np.int64)
        return t

    def _split(self, n):
        k = min(self.threads, max(1, n // self.MIN_RAYS_PER_THREAD))
        bounds = np.linspace(0, n, k + 1).astype(np.int64)
        return [(bounds[i], bounds[i + 1]) for i in range(k) if bounds[i + 1] > bounds[i]]

    def _map(self, fn, n):
        parts = self._split(n)
        if len(parts) <= 1 or self._pool is None:
            return [fn(a, b) for a, b in parts]
        return list(self._pool.map(lambda ab: fn(*ab), parts))

    def occluded(self, origins, directions, tfar):
        """Boolean array: True where the segment [0, tfar] hits a triangle."""
        n = len(tfar)
        if self._scene is None or n == 0:
            return np.zeros(n, bool)
        out = np.empty(n, bool)

        def work(a, b):
            # OCCLUDED returns int32: 0 = occluded, -1 = unoccluded.
            r = self._scene.run(origins[a:b], directions[a:b], dists=tfar[a:b], query='OCCLUDED')
            out[a:b] = np.asarray(r) == 0

        self._map(work, n)
        return out

    def intersect(self, origins, directions, tfar):
        """(prim_id int64 (-1 = miss, index into the full triangle list), u, v, t) per ray.
        The inputs are left unchanged."""
        n = len(tfar)
        prim = np.full(n, -1, np.int64)
        u = np.zeros(n, np.float32)
        v = np.zeros(n, np.float32)
        t = np.full(n, np.inf, np.float32)
        if self._scene is None or n == 0:
            return prim, u, v, t

        def work(a, b):
            # embreex's INTERSECT writes the hit distances into `dists` in place: pass a copy,
            # or the caller's far distances (the camera's, which reconstruction cuts reuse for
            # their corner rays) become hit distances.
            dists = np.array(tfar[a:b], dtype=np.float32, copy=True)
            r = self._scene.run(origins[a:b], directions[a:b], dists=dists, query='INTERSECT', output=1)
            p = np.asarray(r['primID']).astype(np.int64)
            hit = p >= 0
            p[~hit] = -1
            if self._prim_map is not None:
                p[hit] = self._prim_map[p[hit]]
            prim[a:b] = p
            u[a:b] = r['u']
            v[a:b] = r['v']
            t[a:b] = np.where(hit, r['tfar'], np.inf)

        self._map(work, n)
        return prim, u, v, t


def thread_pool(threads=None):
    return ThreadPoolExecutor(max_workers=max(1, threads or os.cpu_count() or 1), thread_name_prefix="lightcuts-embree")
