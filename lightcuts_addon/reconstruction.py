"""Reconstruction cuts (Walter et al. 2005, section 5) for one tile: image subdivision into
blocks, corner samples with lightcuts and impostors, then one reconstruction cut per eye
ray (the core's `CornerCuts` and `ReconstructionCuts`). Knows nothing of bpy.

Image subdivision. The tile is cut into blocks of at most `BLOCK` x `BLOCK` pixels whose
corners lie on the pixel grid. A block is split in four (down to 1 pixel) when

* geometry differs among its corners and its eye samples: a sample or corner misses the
  scene, the material differs (kind and parameters: the BRDF type decides whether two
  impostor sets can be compared), the normals differ by more than `normal_angle`, or the
  hit distance differs by more than `depth_ratio` from the corners' (silhouettes and
  creases between surfaces of the same material and orientation);
* the local shadowing configuration differs: the corners' lightcuts see visible fractions
  (shadowed over unshadowed estimate) that differ by more than `shadow_difference`.

Corner samples are eye rays through the block corners (the camera is recovered exactly
from the tile's own eye rays: directions over their view-axis cosine and the eye
positions are affine in the image position for perspective and orthographic cameras).
Each corner gets a lightcut that keeps the impostors of every node on or above its cut.
An eye sample is linked to the corners of its block with bilinear weights; a corner that
is incompatible with the sample (miss, other material, normal or depth beyond the
thresholds) is left out. A sample with fewer than `min_corners` compatible corners (only
in 1-pixel blocks across silhouettes and creases) is shaded with its own lightcut: with
corners on one side only, interpolation would extrapolate (a wall's top row from the
corners below it, next to a ceiling light) and discarding would miss light that reaches
the sample but not the corners (the ground just past a pillar's edge).
"""
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .sampling import stratified_offsets
from .stats import ReconstructionCounters
from .surface import core_material_kwargs

#: Largest block side in pixels (the paper's 4x4).
BLOCK = 4


@dataclass
class Tile:
    """A tile's eye samples as the pipeline traced them."""
    cam: object  # export.camera.CameraExport of the tile (samples of a pixel contiguous)
    width: int  # pixels per row
    spp: int
    hit: np.ndarray  # (n,) bool per eye sample
    t: np.ndarray  # (n,) hit distance
    pts: tuple  # (position, shading normal, geometric normal, albedo) of the hits, float32
    material: tuple  # the core's material arrays of the hits, or None (all diffuse)


def _core():
    import lightcuts_core
    return lightcuts_core


def _fit_camera(cam, sx, sy):
    """Affine models of eye position and of direction / view cosine in tile pixel coords."""
    d = cam.directions.astype(np.float64)
    zc = cam.view_z.astype(np.float64)
    q = d / zc[:, None]
    e = cam.origins.astype(np.float64) - d * cam.t_offset.astype(np.float64)[:, None]
    a = np.column_stack([np.ones_like(sx), sx, sy])
    cq = np.linalg.lstsq(a, q, rcond=None)[0]
    ce = np.linalg.lstsq(a, e, rcond=None)[0]
    near = float(np.median(cam.t_offset * cam.view_z))
    span = float(np.median(cam.tfar * cam.view_z))
    return cq, ce, near, span


def _corner_rays(model, cx, cy):
    cq, ce, near, span = model
    a = np.column_stack([np.ones(len(cx)), cx, cy])
    q = a @ cq
    lq = np.linalg.norm(q, axis=1)
    d = q / lq[:, None]
    zc = 1.0 / lq
    origins = a @ ce + d * (near / zc)[:, None]
    return SimpleNamespace(origins=np.ascontiguousarray(origins, np.float32),
                           directions=np.ascontiguousarray(d, np.float32),
                           tfar=np.ascontiguousarray(span / zc, np.float32))


def _signature(material, n):
    """Per shading point, a 63-bit hash of its BRDF (kind and parameter bits); 0 = diffuse.

    Equal BRDFs give equal signatures in any batch, so corners and eye samples are
    signed independently (a per-level `np.unique` over all of them cost a quarter of a
    glossy scene's render). A collision (two BRDFs, one signature: about n^2 / 2^63) would
    only let their impostors be compared."""
    if material is None:
        return np.zeros(n, np.int64)
    kind, prm = material[1], material[2]
    words = np.ascontiguousarray(np.where(kind[:, None] == 0, 0.0, prm), np.float32).view(np.uint32)
    with np.errstate(over='ignore'):
        h = np.full(len(kind), 0xCBF29CE484222325, np.uint64) ^ kind.astype(np.uint64)
        for j in range(words.shape[1]):  # FNV-1a over 32-bit words, then a final mix
            h = (h ^ words[:, j].astype(np.uint64)) * np.uint64(0x100000001B3)
        h ^= h >> np.uint64(31)
        h *= np.uint64(0x9E3779B97F4A7C15)
    sig = ((h >> np.uint64(1)) | np.uint64(1)).astype(np.int64)  # positive, odd: never 0 or -1
    return np.where(kind == 0, 0, sig)


class _Points:
    """Shading data of hit samples, indexed like the samples (misses keep zeros)."""

    def __init__(self, n, hit, t, pts, material, sig):
        self.hit = hit
        self.t = np.where(hit, t, np.inf)
        self.pos, self.ns, self.ng, self.albedo = (np.zeros((n, 3), np.float32) for _ in range(4))
        for dst, src in zip((self.pos, self.ns, self.ng, self.albedo), pts):
            dst[hit] = src
        self.sig = np.full(n, -1, np.int64)
        self.sig[hit] = sig
        self.material = None
        if material is not None:
            self.material = (np.zeros((n, 3), np.float32), np.zeros(n, np.uint8),
                             np.zeros((n, material[2].shape[1]), np.float32)) + \
                tuple(np.zeros((n, 3), np.float32) for _ in material[3:])  # smooth normals (bent ones)
            for dst, src in zip(self.material, material):
                dst[hit] = src
            self.material[0][~hit] = (0, 0, 1)

    def arrays(self, idx):
        p = tuple(np.ascontiguousarray(a[idx]) for a in (self.pos, self.ns, self.ng, self.albedo))
        m = None if self.material is None else tuple(np.ascontiguousarray(a[idx]) for a in self.material)
        return p, m


def _compatible(a, ia, b, ib, cos_thr, depth_ratio):
    """Sample ia of `a` and sample ib of `b` may share impostors."""
    ok = a.hit[ia] & b.hit[ib] & (a.sig[ia] == b.sig[ib])
    ok &= np.sum(a.ns[ia] * b.ns[ib], axis=1) >= cos_thr
    # Same surface: each point within depth_ratio * distance of the other's tangent plane
    # (a plane seen at a grazing angle changes depth fast but stays on its plane).
    dp = a.pos[ia] - b.pos[ib]
    lim = depth_ratio * np.minimum(a.t[ia], b.t[ib])
    with np.errstate(invalid='ignore'):
        ok &= (np.abs(np.sum(dp * b.ns[ib], axis=1)) <= lim) & (np.abs(np.sum(dp * a.ns[ia], axis=1)) <= lim)
    return ok


def shade(tile, settings, tree, params, shade_points, driver, should_stop, on_progress):
    """Reconstruction-cut shading of every hit sample of a tile.

    Collaborators: the light `tree` and core ShadingParams `params`, `shade_points(rays)` (the
    pipeline's eye-ray tracing and surface interaction, for corner rays) and `driver` (the
    wavefront driver). Returns (radiance, shadow_rays, lights, cut_size, environment, indirect)
    for the hit samples (as the pipeline's lightcut shading), corner shadow rays per pixel
    (npixels,), per hit sample the decision counts (interpolated, discarded, recursed,
    shadow-rayed, own lightcut), and the tile's ReconstructionCounters."""
    core = _core()
    s, rs = settings, settings.reconstruction
    cam, hit, t, pts, material, spp = tile.cam, tile.hit, tile.t, tile.pts, tile.material, tile.spp
    n = len(hit)
    npix = n // spp
    w = int(tile.width)
    h = npix // w
    offs = stratified_offsets(spp, s.seed)
    pix = np.repeat(np.arange(npix), spp)
    sx = (pix % w) + np.tile(offs[:, 0], npix)
    sy = (pix // w) + np.tile(offs[:, 1], npix)
    sig = _signature(material, int(hit.sum()))
    eye = _Points(n, hit, t, pts, material, sig)
    model = _fit_camera(cam, sx, sy)
    cos_thr = float(np.cos(np.radians(rs.normal_angle)))

    # Corner registry on the (w+1) x (h+1) grid of pixel corners.
    gw = w + 1
    corner_slot = np.full((h + 1) * gw, -1, np.int64)  # grid point -> corner id
    c_hit, c_pts = [], []
    corner_sets = []  # finished CornerCuts, corners numbered in order
    c_cut = np.zeros(0, np.int64)  # corner id -> global index into corner_sets' corners (-1 none)
    c_vis = np.zeros(0, np.float32)
    corner_rays_px = np.zeros(npix, np.float64)

    def add_corners(keys):
        keys = np.unique(keys)
        new = keys[corner_slot[keys] < 0]
        if len(new):
            base = sum(len(x) for x in c_hit)
            corner_slot[new] = base + np.arange(len(new))
            ccam = _corner_rays(model, (new % gw).astype(np.float64), (new // gw).astype(np.float64))
            chit, ct, cp, _em, cm = shade_points(ccam)
            c_hit.append(chit)
            c_pts.append((new, chit, ct, cp, cm))
        return keys

    def corner_points():
        allk = np.concatenate([c[0] for c in c_pts]) if c_pts else np.zeros(0, np.int64)
        m = len(allk)
        hitv = np.concatenate([c[1] for c in c_pts]) if c_pts else np.zeros(0, bool)
        tv = np.concatenate([c[2] for c in c_pts]) if c_pts else np.zeros(0, np.float32)
        parts = [c[3] for c in c_pts if c[1].any()]
        p = tuple(np.concatenate([x[j] for x in parts]) if parts else np.zeros((0, 3), np.float32) for j in range(4))
        mats = [c[4] for c in c_pts if c[1].any()]
        mat = None
        if material is not None:
            mat = (tuple(np.concatenate([x[j] for x in mats]) for j in range(len(material))) if mats else
                   (np.zeros((0, 3), np.float32), np.zeros(0, np.uint8),
                    np.zeros((0, material[2].shape[1]), np.float32)) +
                   tuple(np.zeros((0, 3), np.float32) for _ in material[3:]))
        return allk, m, hitv, tv, p, mat

    # Blocks: (x, y, bw, bh) in tile pixels.
    bx, by = np.meshgrid(np.arange(0, w, BLOCK), np.arange(0, h, BLOCK))
    blocks = np.column_stack([bx.ravel(), by.ravel(), np.minimum(BLOCK, w - bx.ravel()),
                              np.minimum(BLOCK, h - by.ravel())])
    final = []
    size = BLOCK
    while len(blocks):
        x, y, bw, bh = blocks.T
        ck = np.stack([y * gw + x, y * gw + x + bw, (y + bh) * gw + x, (y + bh) * gw + x + bw], 1)
        add_corners(ck.ravel())
        # Rebuild the corner view (all corners so far).
        allk, m, hitv, tv, p, mat = corner_points()
        cdata = _Points(m, hitv, tv, p, mat, _signature(mat, int(hitv.sum())))
        cid = corner_slot[ck]  # (nb, 4) corner ids
        # Geometric test: the four corners against corner 0, every sample against corner 0.
        ok = np.ones(len(blocks), bool)
        for k in range(1, 4):
            ok &= _compatible(cdata, cid[:, 0], cdata, cid[:, k], cos_thr, rs.depth_ratio)
        ok &= cdata.hit[cid[:, 0]]
        px, py = pix % w, pix // w
        # Which block each pixel belongs to (blocks are disjoint).
        grid_blk = np.full((h, w), -1, np.int64)
        for k, (x0, y0, ww, hh) in enumerate(blocks):
            grid_blk[y0:y0 + hh, x0:x0 + ww] = k
        sblk = grid_blk[py, px]
        inb = sblk >= 0
        si = np.nonzero(inb)[0]
        sok = _compatible(eye, si, cdata, cid[sblk[si], 0], cos_thr, rs.depth_ratio)
        bad = np.zeros(len(blocks), bool)
        np.logical_or.at(bad, sblk[si][~sok], True)
        ok &= ~bad
        split = ~ok & (size > 1)
        # Lightcuts at the corners of blocks that stay (passing, or 1-pixel).
        keep = ~split
        need = np.unique(cid[keep].ravel())
        if len(c_cut) < m:
            c_cut = np.concatenate([c_cut, np.full(m - len(c_cut), -2, np.int64)])
            c_vis = np.concatenate([c_vis, np.ones(m - len(c_vis), np.float32)])
        need = need[cdata.hit[need] & (c_cut[need] == -2)]
        if len(need):
            (pp, mm) = cdata.arrays(need)
            extra = core_material_kwargs(mm)
            cc = core.CornerCuts(tree, core.ShadingInput(*pp, **extra), params, **s.lightcut_args())
            driver.run([cc], should_stop)
            base = sum(len(c.visible_fraction()) for c in corner_sets)
            corner_sets.append(cc)
            c_cut[need] = base + np.arange(len(need))
            c_vis[need] = cc.visible_fraction()
            crays = cc.result()[1].astype(np.float64)
            gk = allk[need]
            cpx = np.minimum(gk % gw, w - 1) + np.minimum(gk // gw, h - 1) * w
            np.add.at(corner_rays_px, cpx, crays)
        # Shadowing test on the kept blocks that passed the geometry test.
        # Blocks whose corners have no cut at all have no spread (numpy's nanmax would warn).
        has = c_cut[cid] >= 0
        spread = np.where(has, c_vis[cid], -np.inf).max(1) - np.where(has, c_vis[cid], np.inf).min(1)
        spread = np.where(has.any(1), spread, 0.0)
        shadow_split = ok & (size > 1) & (spread > rs.shadow_difference)
        done = keep & ~shadow_split
        final.append(np.column_stack([blocks[done], cid[done]]))
        nxt = blocks[split | shadow_split]
        size //= 2
        if len(nxt) == 0:
            break
        # Split each block in up to four.
        ch = []
        for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            x0 = nxt[:, 0] + dx * size
            y0 = nxt[:, 1] + dy * size
            ww = np.where(dx == 0, np.minimum(size, nxt[:, 2]), nxt[:, 2] - size)
            hh = np.where(dy == 0, np.minimum(size, nxt[:, 3]), nxt[:, 3] - size)
            sel = (ww > 0) & (hh > 0)
            ch.append(np.column_stack([x0, y0, ww, hh])[sel])
        blocks = np.concatenate(ch)

    final = np.concatenate(final) if final else np.zeros((0, 8), np.int64)
    # Eye samples -> their final block, four corners and bilinear weights.
    grid_blk = np.full((h, w), -1, np.int64)
    for k, (x0, y0, ww, hh) in enumerate(final[:, :4]):
        grid_blk[y0:y0 + hh, x0:x0 + ww] = k
    sblk = grid_blk[pix // w, pix % w]
    fb = final[sblk]
    fx = np.clip((sx - fb[:, 0]) / fb[:, 2], 0.0, 1.0)
    fy = np.clip((sy - fb[:, 1]) / fb[:, 3], 0.0, 1.0)
    wts = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], 1)
    cids = fb[:, 4:8]
    gidx = np.full((n, 4), -1, np.int64)
    for k in range(4):
        okk = _compatible(eye, np.arange(n), cdata, cids[:, k], cos_thr, rs.depth_ratio) & (c_cut[cids[:, k]] >= 0)
        gidx[okk, k] = c_cut[cids[okk, k]]
    # A compatible corner always counts a little (a sample on the far corner has weight 0).
    wts = np.where(gidx >= 0, np.maximum(wts, 1e-3), 0.0).astype(np.float32)
    linked = hit & ((gidx >= 0).sum(1) >= max(1, min(4, int(rs.min_corners))))
    own = hit & ~linked

    integs, parts = [], []
    if linked.any():
        (pp, mm) = eye.arrays(linked)
        extra = core_material_kwargs(mm)
        rc = core.ReconstructionCuts(tree, corner_sets, core.ShadingInput(*pp, **extra),
                                     np.ascontiguousarray(gidx[linked]), np.ascontiguousarray(wts[linked]), params,
                                     similarity=rs.similarity, glossy_coherence=rs.glossy_coherence,
                                     verify_fraction=rs.verify_fraction, **s.lightcut_args())
        integs.append(rc)
        parts.append(linked)
    if own.any():
        (pp, mm) = eye.arrays(own)
        extra = core_material_kwargs(mm)
        integs.append(core.Integrator.lightcuts(tree, core.ShadingInput(*pp, **extra), params, **s.lightcut_args()))
        parts.append(own)
    if integs:
        driver.run(integs, should_stop, on_progress)
    rad = np.zeros((n, 3), np.float32)
    env = np.zeros((n, 3), np.float32)
    ind = np.zeros((n, 3), np.float32)
    sr, ln, cs = (np.zeros(n, np.float64) for _ in range(3))
    dec = np.zeros((n, 5), np.float64)
    for g, sel in zip(integs, parts):
        r, a, b, c = g.result()
        rad[sel], sr[sel], ln[sel], cs[sel] = r, a, b, c
        env[sel] = g.environment()
        ind[sel] = g.indirect()
        if hasattr(g, "decisions"):
            dec[sel, :4] = g.decisions()
        else:
            dec[sel, 4] = 1.0
    counts = ReconstructionCounters(
        *(int(dec[hit, k].sum()) for k in range(5)), corners=int(sum(len(c.visible_fraction()) for c in corner_sets)),
        blocks=len(final), corner_rays=int(corner_rays_px.sum()))
    return (rad[hit], sr[hit], ln[hit], cs[hit], env[hit], ind[hit]), corner_rays_px, dec[hit], counts
