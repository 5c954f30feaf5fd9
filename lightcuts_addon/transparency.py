"""Rays through see-through surfaces (numpy and the tracers, no bpy): Principled Alpha, the
Transparent BSDF, mixes of them with a BSDF, volume boundaries and holdouts (export/opacity.py
says what each material is).

A surface is `w * BSDF + (1 - w) * rest`, `rest` see-through with colour C or a holdout.

- Eye rays (`eye_paths`): continued past every see-through hit (Embree INTERSECT again from
  just behind it); as in Cycles, the surfaces up to *Transparent* max bounces (at least the first)
  are lit and the path ends at the next one, whose holdout still counts (its emission does not,
  unlike Cycles); layer k of a path carries
  the throughput `T_k` (the product of the (1 - w) C it passed), its BSDF is shaded with weight
  `T_k w_k`, a holdout adds `mean(T_k) (1 - w_k)` to the pixel's transparency, and what leaves
  the scene carries `T` to the background (or to the alpha with Film > Transparent).
- Shadow rays (`ShadowVisibility`): the transmittance is 0 on any opaque hit (one OCCLUDED query
  on the opaque casters), 1 when no see-through caster is on the segment (one OCCLUDED query
  on those), else the product of `mean((1 - w) C)` over every see-through hit (Embree
  INTERSECT, walking), 0 beyond the same bound. Only rays that meet a see-through caster take
  the walk; the order of the hits does not matter for a product.
  Cycles gives a shadow ray from behind k see-through surfaces a bound of max - k; here every
  shadow ray gets the full bound. Shadow rays carry one transmittance: a coloured see-through
  part shadows in grey (its mean; export/opacity.py names it).
A scene without see-through or holdout surfaces never comes here (pipeline.py)."""
from dataclasses import dataclass

import numpy as np

_F32_EPS = float(np.finfo(np.float32).eps)


@dataclass
class Layer:
    """The hits of one transparent bounce of the eye rays that got that far."""
    sample: np.ndarray  # (k,) int64 eye-sample index
    prim: np.ndarray  # (k,) int64 triangle
    u: np.ndarray  # (k,) float32 barycentrics
    v: np.ndarray
    t: np.ndarray  # (k,) float32 distance from the eye ray's origin
    weight: np.ndarray  # (k, 3) float64 weight of the BSDF: throughput x opacity
    opacity: np.ndarray  # (k,) float64 BSDF weight w at the hit (Cycles' alpha there, 1 - see-through)


@dataclass
class EyePaths:
    """Eye rays walked through see-through surfaces."""
    layers: list  # of Layer, in bounce order
    escaped: np.ndarray  # (n, 3) throughput of each eye sample that left the scene (0 otherwise)
    holdout: np.ndarray  # (n,) alpha removed by holdouts
    bounces: int  # surfaces lit per path at most
    #: Every surface an eye ray met: (sample, distance, mean(T (1 - see-through))) arrays, for
    #: the Mist pass (Cycles weights each surface's mist by its throughput and alpha).
    coverage: tuple = None


class Transparency:
    """Per-material and per-triangle opacities of a scene (`MeshExport`), and the walks."""

    def __init__(self, mesh, max_bounces, ray_epsilon):
        self.mesh = mesh
        self.max_bounces = max(0, int(max_bounces))
        self.ray_epsilon = float(ray_epsilon)
        ops = [m.opacity for m in mesh.materials]
        self.opacity = ops
        self.mat_clear = np.array([not o.opaque for o in ops], bool)
        self.mat_holdout = np.array([o.holdout and not o.opaque for o in ops], bool)
        self.mat_rest = np.array([o.transparent if not o.holdout else (0.0, 0.0, 0.0) for o in ops],
                                 np.float64).reshape(-1, 3)
        holdout_obj = mesh.holdout if mesh.holdout is not None else np.zeros(len(mesh.triangles), bool)
        self.tri_holdout = holdout_obj
        mat = mesh.material
        self.tri_clear = (self.mat_clear[mat] if len(mat) else np.zeros(0, bool)) | holdout_obj
        #: Triangles whose shadow is not simply opaque (some light can pass them).
        self.tri_see_through = (self.mat_clear & (self.mat_rest.max(1) > 0))[mat] & ~holdout_obj \
            if len(mat) else np.zeros(0, bool)

    def describe(self):
        """One line for the render's simulation report."""
        mats = int(self.mat_clear.sum())
        objs = "holdout objects, " if self.tri_holdout.any() else ""
        return (f"{mats} see-through or holdout material{'s' if mats != 1 else ''}, {objs}"
                f"{int(self.tri_clear.sum())} triangles, at most {self.max_bounces} transparent bounces")

    @property
    def any(self):
        return bool(self.tri_clear.any())

    @property
    def holdouts(self):
        return bool(self.tri_holdout.any() or (self.mat_holdout[self.mesh.material].any()
                                              if len(self.mesh.material) else False))

    # -- closures at hits ---------------------------------------------------------------------
    def weights(self, prim, u, v):
        """(w (k,), see-through colour (k, 3), holdout weight (k,)) at hits: the BSDF weight,
        the colour a ray continues with, the alpha a holdout takes."""
        mesh = self.mesh
        k = len(prim)
        mat = mesh.material[prim]
        w = np.ones(k)
        rest = np.zeros((k, 3))
        hold = np.zeros(k)
        uv = None
        for m in np.unique(mat[self.mat_clear[mat]]):
            sel = mat == m
            op = self.opacity[m]
            if op.texture is not None and uv is None:
                tuv = mesh.uvs[prim].astype(np.float64)
                uu, vv = u[:, None].astype(np.float64), v[:, None].astype(np.float64)
                uv = (1.0 - uu - vv) * tuv[:, 0] + uu * tuv[:, 1] + vv * tuv[:, 2]
            wm = op.at(None if uv is None else uv[sel], int(sel.sum()))
            w[sel] = wm
            if op.holdout:
                hold[sel] = 1.0 - wm
            else:
                rest[sel] = (1.0 - wm)[:, None] * np.asarray(op.transparent, np.float64)[None, :]
        ho = self.tri_holdout[prim]
        if ho.any():
            w[ho], rest[ho], hold[ho] = 0.0, 0.0, 1.0
        return w, rest, hold

    def _behind(self, prim, u, v, directions):
        """Origins just behind hits (on the far side of their triangle's plane) for rays going on."""
        mesh = self.mesh
        tri = mesh.triangles[prim]
        v0, v1, v2 = (mesh.vertices[tri[:, j]].astype(np.float64) for j in range(3))
        uu, vv = u[:, None].astype(np.float64), v[:, None].astype(np.float64)
        pos = (1.0 - uu - vv) * v0 + uu * v1 + vv * v2
        ng = np.cross(v1 - v0, v2 - v0)
        ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-300)
        side = np.where(np.sum(ng * directions, axis=1) > 0, 1.0, -1.0)  # along the ray
        eps = self.ray_epsilon + np.abs(pos).max(1) * 8.0 * _F32_EPS
        return pos + ng * (side * eps)[:, None], pos

    # -- eye rays -----------------------------------------------------------------------------
    def eye_paths(self, tracer, origins, directions, tfar, first=None):
        """Walk eye rays (float32 arrays) through see-through surfaces. `first`: the tracer's
        (prim, u, v, t) of the rays, when already traced."""
        n = len(tfar)
        prim, u, v, t = first if first is not None else tracer.intersect(origins, directions, tfar)
        alive = np.arange(n)
        through = np.ones((n, 3))
        t_base = np.zeros(n)
        escaped = np.zeros((n, 3))
        holdout = np.zeros(n)
        layers = []
        cov = []
        d64 = directions.astype(np.float64)
        # Cycles lights the surfaces up to its bound (at least the first one) and ends the path at
        # the next one (PATH_RAY_TERMINATE_ON_NEXT_SURFACE: its holdout counts, it is not lit).
        lit = max(1, self.max_bounces)
        for bounce in range(lit + 1):
            hit = prim >= 0
            miss = alive[~hit]
            escaped[miss] = through[~hit]
            alive, prim, u, v, t, through, t_base = (a[hit] for a in (alive, prim, u, v, t, through, t_base))
            if not len(alive):
                break
            w, rest, hold = self.weights(prim, u, v)
            holdout[alive] += through.mean(1) * hold
            cov.append((alive, t_base + t, (through * (1.0 - rest)).mean(1)))
            if bounce == lit:
                break
            shade = w > 0
            if shade.any():
                layers.append(Layer(alive[shade], prim[shade], u[shade], v[shade],
                                    (t_base + t)[shade].astype(np.float32), through[shade] * w[shade, None],
                                    w[shade]))
            through = through * rest
            go = (through.max(1) > 0) & self.tri_clear[prim]
            if not go.any():
                break
            alive, prim, u, v, t, through, t_base = (a[go] for a in (alive, prim, u, v, t, through, t_base))
            o2, _pos = self._behind(prim, u, v, d64[alive])
            t_base = t_base + t
            rem = np.maximum(tfar[alive].astype(np.float64) - t_base, 0.0)
            prim, u, v, t = tracer.intersect(np.ascontiguousarray(o2, np.float32),
                                             np.ascontiguousarray(directions[alive]),
                                             np.ascontiguousarray(rem, np.float32))
        coverage = tuple(np.concatenate([c[j] for c in cov]) if cov else np.zeros(0) for j in range(3))
        return EyePaths(layers, escaped, holdout, lit, coverage)


class ShadowVisibility:
    """Shadow-ray transmittance through see-through casters (float32, 1 = unoccluded), for the
    wavefront driver. Built only when some shadow caster is see-through."""

    def __init__(self, transparency, opaque_tracer, clear_tracer):
        self.tr = transparency
        self.opaque = opaque_tracer
        self.clear = clear_tracer
        self.walked = 0  # rays that took the walk (stats)

    def __call__(self, origins, directions, tfar):
        vis = (~self.opaque.occluded(origins, directions, tfar)).astype(np.float32)
        idx = np.flatnonzero(vis > 0)
        if not len(idx):
            return vis
        meets = self.clear.occluded(origins[idx], directions[idx], tfar[idx])
        idx = idx[meets]
        if not len(idx):
            return vis
        self.walked += len(idx)
        o = origins[idx]
        d = directions[idx]
        rem = tfar[idx].astype(np.float64)
        trans = np.ones(len(idx))
        alive = np.arange(len(idx))
        for hits in range(self.tr.max_bounces + 2):
            prim, u, v, t = self.clear.intersect(o, d, rem.astype(np.float32))
            hit = prim >= 0
            alive, prim, u, v, t, o, d, rem = (a[hit] for a in (alive, prim, u, v, t, o, d, rem))
            if not len(alive):
                break
            if hits == self.tr.max_bounces:
                trans[alive] = 0.0  # more see-through hits than Cycles' bound: opaque, as Cycles
                break
            _w, rest, _hold = self.tr.weights(prim, u, v)
            trans[alive] *= rest.mean(1)
            go = trans[alive] > 0
            alive, prim, u, v, t, o, d, rem = (a[go] for a in (alive, prim, u, v, t, o, d, rem))
            if not len(alive):
                break
            o2, _pos = self.tr._behind(prim, u, v, d.astype(np.float64))
            rem = np.maximum(rem - t.astype(np.float64) - 2.0 * self.tr.ray_epsilon, 0.0)
            o = np.ascontiguousarray(o2, np.float32)
            d = np.ascontiguousarray(d)
        vis[idx] = trans.astype(np.float32)
        return vis


#: Cycles' Film > Pass Alpha Threshold default: data passes (Depth, Normal, indices) come from the
#: first surface at least this opaque.
PASS_ALPHA_THRESHOLD = 0.5


@dataclass
class Layered:
    """An eye batch's see-through part, for the pipeline: the primary layer (one shading point
    per eye sample: the first layer at least PASS_ALPHA_THRESHOLD opaque, else the first one
    with a BSDF) is shaded like an opaque scene's hits (reconstruction cuts included); the
    other layers are shaded with their own cuts and added with their weights."""
    primary: Layer  # sorted by sample
    pass_valid: np.ndarray  # (k,) bool per primary point: opaque enough for the data passes
    secondary: Layer
    escaped: np.ndarray  # (n, 3)
    holdout: np.ndarray  # (n,)
    coverage: tuple  # EyePaths.coverage


def split(paths, n):
    """`Layered` from `EyePaths` of n eye samples."""
    if paths.layers:
        cat = Layer(*(np.concatenate([getattr(x, f) for x in paths.layers]) for f in Layer.__dataclass_fields__))
        depth = np.concatenate([np.full(len(x.sample), i) for i, x in enumerate(paths.layers)])
    else:
        i0, f0 = np.zeros(0, np.int64), np.zeros(0, np.float32)
        cat = Layer(i0, i0, f0, f0, f0, np.zeros((0, 3)), np.zeros(0))
        depth = i0
    # Primary: per sample the first layer over the threshold, else its first layer.
    key = np.where(cat.opacity >= PASS_ALPHA_THRESHOLD, 0, 1) * (paths.bounces + 2) + depth
    order = np.lexsort((key, cat.sample))
    s = cat.sample[order]
    first = np.ones(len(s), bool)
    first[1:] = s[1:] != s[:-1]
    pick = order[first]
    rest = np.setdiff1d(np.arange(len(cat.sample)), pick)
    take = lambda idx: Layer(*(getattr(cat, f)[idx] for f in Layer.__dataclass_fields__))  # noqa: E731
    primary = take(pick)
    return Layered(primary, primary.opacity >= PASS_ALPHA_THRESHOLD, take(rest), paths.escaped, paths.holdout,
                   paths.coverage)
