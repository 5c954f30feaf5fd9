"""The native core through its Python API: input validation and an independent numpy
brute-force sum (with visibility from embreex directly) as ground truth."""
import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def core(addon):
    import lightcuts_core
    return lightcuts_core


def make_lights(core, n, rng, kinds=(0, 1, 2)):
    kind = rng.choice(kinds, n).astype(np.uint8)
    pos = rng.uniform(-2, 2, (n, 3)).astype(np.float32)
    pos[:, 2] = rng.uniform(0.5, 3.0, n)
    d = rng.normal(size=(n, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.2
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pos[kind == 2] = d[kind == 2]
    normal = np.tile(np.float32([0, 0, -1]), (n, 1))
    inten = rng.uniform(0, 5, (n, 3)).astype(np.float32)
    spot_cos = np.full(n, -2.0, np.float32)
    spot_inv = np.ones(n, np.float32)
    shadow = rng.random(n) < 0.8
    arrays = (kind, pos, normal, inten, spot_cos, spot_inv, shadow)
    return core.Lights(*arrays), arrays


def brute_force(arrays, P, N, albedo, occluded_fn):
    """Sum of M G V I per point in float64, written independently of the core."""
    kind, pos, normal, inten, _, _, shadow = arrays
    out = np.zeros((len(P), 3))
    for i in range(len(kind)):
        if kind[i] == 2:
            w = np.broadcast_to(pos[i].astype(np.float64), P.shape)
            dist = np.full(len(P), np.inf)
            g = np.ones(len(P))
        else:
            v = pos[i] - P
            dist = np.linalg.norm(v, axis=1)
            w = v / dist[:, None]
            g = 1.0 / dist ** 2
            if kind[i] == 1:
                g = g * np.maximum(0.0, -(w @ normal[i]))
        cos = np.maximum(0.0, np.sum(N * w, axis=1))
        contrib = albedo * inten[i] * (cos * g / math.pi)[:, None]
        if shadow[i]:
            contrib[occluded_fn(P, w, dist)] = 0.0
        out += contrib
    return out


def test_reference_equals_an_independent_brute_force_sum(core, addon):
    rng = np.random.default_rng(7)
    lights, arrays = make_lights(core, 60, rng)
    # Ground plane z=0 with a floating occluder quad at z=0.3 over part of it.
    V = np.float32([[-0.5, -0.5, 0.3], [0.8, -0.5, 0.3], [0.8, 0.6, 0.3], [-0.5, 0.6, 0.3]])
    T = np.int32([[0, 1, 2], [0, 2, 3]])
    tracer = addon.tracer.Tracer(V, T)
    P = np.column_stack([rng.uniform(-1.5, 1.5, 400), rng.uniform(-1.5, 1.5, 400), np.zeros(400)]).astype(np.float32)
    N = np.tile(np.float32([0, 0, 1]), (400, 1))
    albedo = rng.uniform(0.1, 0.9, (400, 3)).astype(np.float32)

    def occluded(P, w, dist):
        # Analytic: the segment towards the light crosses the quad plane inside the quad.
        t = (0.3 - P[:, 2]) / np.where(w[:, 2] > 0, w[:, 2], np.inf)
        x, y = P[:, 0] + t * w[:, 0], P[:, 1] + t * w[:, 1]
        return (w[:, 2] > 0) & (t < dist) & (x > -0.5) & (x < 0.8) & (y > -0.5) & (y < 0.6)

    want = brute_force(arrays, P.astype(np.float64), N.astype(np.float64), albedo.astype(np.float64), occluded)
    integ = core.Integrator.reference(lights, P, N, N, albedo)
    while (b := integ.next_rays(1000)) is not None:
        integ.set_visibility(~tracer.occluded(*b))
    rad, rays, evaluated, _ = integ.result()
    np.testing.assert_allclose(rad, want, rtol=2e-5, atol=1e-7)
    assert (evaluated == 60).all()
    assert rays.max() <= arrays[6].sum()


@pytest.mark.parametrize("bad, message", [
    (lambda a: a[3].__setitem__((0, 0), np.nan), "intensity"),
    (lambda a: a[3].__setitem__((1, 2), -1.0), "intensity"),
    (lambda a: a[0].__setitem__(2, 7), "kind"),
    (lambda a: a[1].__setitem__((3, 1), np.inf), "finite"),
])
def test_bad_lights_raise_clear_errors(core, bad, message):
    rng = np.random.default_rng(1)
    _, arrays = make_lights(core, 10, rng, kinds=(0,))
    arrays = [np.array(x) for x in arrays]
    bad(arrays)
    with pytest.raises(ValueError, match=message):
        core.Lights(*arrays)


def test_bad_shapes_and_protocol_misuse_raise(core):
    rng = np.random.default_rng(2)
    lights, arrays = make_lights(core, 5, rng)
    with pytest.raises(ValueError, match="shape"):
        core.Lights(arrays[0], arrays[1][:4], *arrays[2:])
    P = np.zeros((3, 3), np.float32)
    N = np.tile(np.float32([0, 0, 1]), (3, 1))
    with pytest.raises(ValueError, match="shape"):
        core.Integrator.reference(lights, P, N[:2], N, N)
    bad = P.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        core.Integrator.reference(lights, bad, N, N, N)
    integ = core.Integrator.reference(lights, P, N, N, N * 0.5)
    b = integ.next_rays(100)
    with pytest.raises(RuntimeError):
        integ.next_rays(100)  # the previous batch is unanswered
    with pytest.raises(ValueError, match="entries"):
        integ.set_visibility(np.ones(len(b[2]) + 1, bool))


def test_tracer_queries_leave_their_inputs_unchanged(addon):
    # embreex writes hit distances into the distance buffer it is given; the camera's far
    # distances are reused after the primary trace (reconstruction corner rays), so the
    # tracer must hand Embree copies. Enough rays to be split over threads.
    V = np.float32([[-1, -1, 1], [1, -1, 1], [0, 1, 1]])
    tracer = addon.tracer.Tracer(V, np.int32([[0, 1, 2]]), threads=2)
    n = 3 * addon.tracer.Tracer.MIN_RAYS_PER_THREAD
    rng = np.random.default_rng(3)
    o = np.column_stack([rng.uniform(-0.2, 0.2, (n, 2)), np.zeros(n)]).astype(np.float32)
    d = np.tile(np.float32([0, 0, 1]), (n, 1))
    d[::2] = (0, 0, -1)  # half miss
    far = rng.uniform(2.0, 50.0, n).astype(np.float32)
    keep = (o.copy(), d.copy(), far.copy())
    prim, _u, _v, t = tracer.intersect(o, d, far)
    assert (prim[1::2] == 0).all() and (prim[::2] == -1).all()
    np.testing.assert_allclose(t[1::2], 1.0, rtol=1e-6)
    occ = tracer.occluded(o, d, far)
    assert occ[1::2].all() and not occ[::2].any()
    for a, b in zip((o, d, far), keep):
        np.testing.assert_array_equal(a, b)
