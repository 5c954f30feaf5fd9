"""Indirect light by instant radiosity (Keller 1997; Walter et al. 2005, section 5):
photons are traced from every emitter of the scene and leave a virtual point light (VPL)
at each diffuse hit; the VPLs are oriented point lights of the *indirect* group, so the
lightcut over direct and indirect lights is chosen together ("more lights = more indirect
detail") while `LC Indirect` stays exact (the core builds separate trees per group).

A pipeline stage, not export: it traces rays, with the Renderer's Embree scene of shadow
casting triangles, once per render, before the light trees are built. Knows nothing of bpy.

Emitters are the point lights already exported (they ARE the scene's emitters): omni
points (point and spot lights), oriented points (area-light samples, emissive triangles)
and directional lights (sun, world/sky), whose photons start on a disc covering the scene
bounds. Photons are allocated to emitters in proportion to power (systematic sampling,
one seeded offset), directions come from a seeded rank-1 (R2) sequence, so the VPL set is
deterministic from the seed and well stratified per emitter.

Units, so that one bounce matches Cycles' diffuse_bounces = 1 (derivation):
- a photon carries flux: omni light of intensity I [W/sr] emits 4 pi I (times the spot
  attenuation of its direction); an oriented light of intensity I cos(theta) emits pi I;
  a directional light of irradiance E [W/m^2] sends E pi R^2 through a disc of radius R.
  With N photons and the emitter picked with probability p_l, each photon carries
  flux_l / (N p_l) (RGB);
- a photon of flux F reaching a diffuse surface of albedo rho is reflected as a
  Lambertian emitter of flux rho F: radiant intensity (rho F / pi) cos(theta) around the
  surface normal. That is the VPL: an oriented point light of intensity rho F / pi;
- the path continues with a cosine-weighted direction; the BRDF x cosine / pdf ratio is
  rho, so the photon's flux becomes rho F. A VPL is deposited at every hit up to the
  bounce count: the VPLs of hit k light the shading points with k-bounce light (hit 1 =
  Cycles' one diffuse bounce: camera -> A -> B -> light, with B the VPL). Fixed depth,
  no Russian roulette: deterministic, and the last bounce needs no continuation ray.

Glossy materials (Principled, Glossy BSDF): photons are reflected by their diffuse part
only (the `albedo` the exporter computes, base colour x (1 - metallic); 0 for Glossy): the
specular lobe's energy is dropped from the indirect light (a darker indirect, no glossy
caustics). Receivers still shade VPL light with their full BSDF.

Clamp: a VPL's 1/d^2 is clamped at `vpl_clamp_distance` in the core (estimate and bound),
see `ShadingParams::vpl_min_distance`; the removed energy is measured in
tests/test_indirect.py and bench/indirect.py (README: "Indirect light").
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import surface
from .export.lights import DIRECTIONAL, NO_SPOT_COS, NO_SPOT_SMOOTH, OMNI, ORIENTED, LightExport
from .sampling import cosine_directions, orthonormal_frames, r2, sphere_directions

#: VPLs are deposited this fraction of the scene diagonal above their surface (see below).
VPL_OFFSET = 1e-3


@dataclass
class VplResult:
    lights: LightExport  # oriented lights, the indirect group
    bounces: int
    paths: int  # photons emitted
    per_bounce: list = field(default_factory=list)  # VPLs deposited at hit 1, 2, ...
    rays: int = 0
    seconds: float = 0.0


def _spot_attenuation(axis, w, cos_half, smooth_inv):
    """Cycles' smoothstep cone, as lights.rs `Spot::attenuation` (1 where there is no cone)."""
    x = np.sum(axis * w, axis=1) - cos_half
    with np.errstate(invalid='ignore', over='ignore'):
        t = np.where(x > 0.0, np.minimum(x * smooth_inv, 1.0), 0.0)
    t = np.nan_to_num(t, nan=1.0)
    att = t * t * (3.0 - 2.0 * t)
    return np.where(cos_half < -1.5, 1.0, att)


def emitter_flux(lights, disc_radius):
    """RGB flux [W] each point light emits (directional: through the scene disc)."""
    k = lights.kind
    inten = lights.intensity.astype(np.float64)
    scale = np.where(k == OMNI, 4.0 * math.pi, np.where(k == ORIENTED, math.pi, math.pi * disc_radius ** 2))
    flux = inten * scale[:, None]
    # Spots: allocate by the cone's solid angle (the attenuation then weights each photon).
    spot = (k == OMNI) & (lights.spot_cos_half > -1.5)
    if spot.any():
        frac = np.clip(0.5 * (1.0 - lights.spot_cos_half[spot].astype(np.float64)), 1e-6, 1.0)
        flux[spot] *= frac[:, None]
    return flux, spot


def emit_photons(lights, n, seed, center, radius, eps):
    """(origins, directions, flux (n,3)) of n photons from every emitter, by power."""
    flux, spot = emitter_flux(lights, radius)
    power = flux.sum(1)
    total = power.sum()
    if not (total > 0.0) or n <= 0:
        return None
    rng = np.random.default_rng([int(seed), 0x1D1CEC7])
    p = power / total
    cdf = np.cumsum(p)
    cdf[-1] = 1.0
    # Systematic sampling of the power CDF: photons of one emitter are consecutive.
    idx = np.searchsorted(cdf, (np.arange(n) + rng.random()) / n, side='right')
    idx = np.minimum(idx, len(p) - 1)
    photon_flux = flux[idx] / (n * p[idx, None])
    u = r2(n, rng.random(2))
    kind = lights.kind[idx]
    pos = lights.position[idx].astype(np.float64)
    nrm = lights.normal[idx].astype(np.float64)
    origins = pos.copy()
    dirs = np.empty((n, 3))
    om = kind == OMNI
    if om.any():
        w = sphere_directions(u[om])
        dirs[om] = w
        sp = spot[idx] & om
        if sp.any():
            att = np.ones(n)
            att[sp] = _spot_attenuation(nrm[sp], dirs[sp], lights.spot_cos_half[idx][sp].astype(np.float64),
                                        lights.spot_smooth_inv[idx][sp].astype(np.float64))
            # The allocation used the cone's solid angle; the estimate is flux x att / frac.
            frac = np.clip(0.5 * (1.0 - lights.spot_cos_half[idx][sp].astype(np.float64)), 1e-6, 1.0)
            photon_flux[sp] *= (att[sp] / frac)[:, None]
    ori = kind == ORIENTED
    if ori.any():
        dirs[ori] = cosine_directions(nrm[ori], u[ori])
        origins[ori] += nrm[ori] * eps  # emissive triangles sit on geometry
    dr = kind == DIRECTIONAL
    if dr.any():
        w = pos[dr] / np.linalg.norm(pos[dr], axis=1, keepdims=True)  # towards the light
        t, b = orthonormal_frames(w)
        r = radius * np.sqrt(u[dr, 0])
        phi = 2.0 * math.pi * u[dr, 1]
        origins[dr] = center + w * (2.0 * radius) + t * (r * np.cos(phi))[:, None] + b * (r * np.sin(phi))[:, None]
        dirs[dr] = -w
    return origins, dirs, photon_flux


def generate_vpls(tracer, mesh, lights, count, bounces, seed, far, diagonal, extent=None):
    """VPLs for `bounces` diffuse bounces from `count / bounces` photon paths.

    `tracer`: a `tracer.Tracer` over the light-blocking triangles (prim ids index `mesh`).
    Every bounce traces all live paths as one batch. Returns a `VplResult` (its lights may
    be empty when every photon leaves the scene)."""
    t0 = time.perf_counter()
    bounces = int(bounces)
    paths = max(1, int(math.ceil(count / max(bounces, 1))))
    result = VplResult(LightExport.empty(), bounces, 0)
    if bounces <= 0 or len(lights) == 0 or mesh.triangle_count == 0:
        return result
    # Photons of directional lights start on a disc over the scene's (robust) extent.
    if extent is None:
        extent = (mesh.vertices.min(0), mesh.vertices.max(0))
    vmin, vmax = (np.asarray(e, np.float64) for e in extent)
    center = 0.5 * (vmin + vmax)
    radius = 0.5 * max(float(np.linalg.norm(vmax - vmin)), 1e-6) * 1.01
    eps = 1e-5 * diagonal
    emitted = emit_photons(lights, paths, seed, center, radius, eps)
    if emitted is None:
        return result
    o, d, flux = emitted
    result.paths = paths
    rng = np.random.default_rng([int(seed), 0xB0B5])
    out_p, out_n, out_i = [], [], []
    for b in range(bounces):
        if not len(o):
            result.per_bounce.append(0)
            continue
        prim, u, v, _t = tracer.intersect(np.ascontiguousarray(o, np.float32), np.ascontiguousarray(d, np.float32),
                                         np.full(len(o), far, np.float32))
        result.rays += len(o)
        hit = prim >= 0
        prim, u, v, d, flux = prim[hit], u[hit], v[hit], d[hit], flux[hit]
        surf = surface.hit_surface(mesh, prim, u, v, d, tracer.threads)
        pos, ng, ns = surf.position, surf.geom_normal, surf.normal
        albedo = surface.reflectance(mesh, surf)[0]
        inten = flux * albedo / math.pi
        keep = inten.max(1) > 0.0
        # VPLs sit VPL_OFFSET x diagonal above their surface. Not only so that shadow rays
        # towards them never end inside it: the core's normal cones are f32 and
        # conservative (a cone of identical normals still has a half-angle of about 3.5e-4
        # rad), so a cluster of VPLs exactly in the plane of a receiver gets a cosine bound
        # > 0 although every VPL contributes 0; the cut then spends its whole max cut size
        # refining such zero clusters and stops with coarse, over-estimated ones (measured:
        # +13% indirect and 4.3 fireflies with 40k VPLs). An offset of 1e-3 of the scene
        # diagonal puts coplanar VPLs below every receiver's horizon by more than the cone
        # slack (1e-3 > 3.5e-4 rad at the scene's size) while moving light by 1/50 of a
        # 5 cm clamp in the Cornell box.
        out_p.append(pos[keep] + ng[keep] * (VPL_OFFSET * diagonal))
        out_n.append(ns[keep])
        out_i.append(inten[keep])
        result.per_bounce.append(int(keep.sum()))
        if b + 1 == bounces:
            break
        # Continue: cosine-weighted around the shading normal, flux x albedo.
        alive = keep & np.isfinite(inten).all(1)
        pos, ng, ns, flux = pos[alive], ng[alive], ns[alive], (flux * albedo)[alive]
        d = cosine_directions(ns, r2(len(ns), rng.random(2)))
        ok = np.sum(d * ng, axis=1) > 1e-6  # below the geometric surface: the path ends
        mag = np.abs(pos[ok]).max(1, keepdims=True) if ok.any() else np.zeros((0, 1))
        o = pos[ok] + ng[ok] * (eps + 8.0 * np.finfo(np.float32).eps * mag)
        d, flux = d[ok], flux[ok]
    if out_p:
        pos = np.concatenate(out_p)
        n = len(pos)
        inten = np.concatenate(out_i)
        lx = LightExport(
            kind=np.full(n, ORIENTED, np.uint8),
            position=np.ascontiguousarray(pos, np.float32),
            normal=np.ascontiguousarray(np.concatenate(out_n), np.float32),
            intensity=np.ascontiguousarray(np.clip(np.nan_to_num(inten, nan=0.0, posinf=0.0), 0.0, None), np.float32),
            spot_cos_half=np.full(n, NO_SPOT_COS, np.float32),
            spot_smooth_inv=np.full(n, NO_SPOT_SMOOTH, np.float32),
            cast_shadow=np.ones(n, bool),
            counts={'VPL': (paths, n)},
            source=np.zeros(n, np.int32),
            source_names=["indirect light (VPLs)"],
        )
        result.lights = lx
    result.seconds = time.perf_counter() - t0
    return result
