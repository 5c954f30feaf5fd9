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


def params(core, **kw):
    return core.ShadingParams(min_distance=1e-4, ray_epsilon=1e-5, far=1e7, **kw)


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
    integ = core.Integrator.reference(lights, core.ShadingInput(P, N, N, albedo), params(core))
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
        core.ShadingInput(P, N[:2], N, N)
    bad = P.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        core.ShadingInput(bad, N, N, N)
    integ = core.Integrator.reference(lights, core.ShadingInput(P, N, N, N * 0.5), params(core))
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


def test_shading_input_and_params_are_validated_once(core):
    P = np.zeros((3, 3), np.float32)
    N = np.tile(np.float32([0, 0, 1]), (3, 1))
    assert len(core.ShadingInput(P, N, N, N)) == 3
    with pytest.raises(ValueError, match="together"):
        core.ShadingInput(P, N, N, N, view=N)
    with pytest.raises(ValueError, match="material_params must have shape"):
        core.ShadingInput(P, N, N, N, view=N, material_kind=np.ones(3, np.uint8),
                          material_params=np.zeros((3, 4), np.float32))
    prm = np.full((3, 11), 0.5, np.float32)
    prm[1, 3] = np.nan
    with pytest.raises(ValueError, match="shading point 1: material_params contains NaN"):
        core.ShadingInput(P, N, N, N, view=N, material_kind=np.full(3, 2, np.uint8), material_params=prm)
    p = params(core, vpl_clamp_distance=0.5)
    assert (p.min_distance, p.vpl_clamp_distance, p.vpl_glossy_clamp) == (pytest.approx(1e-4), 0.5, 0.0)
    with pytest.raises(TypeError):
        core.ShadingParams(1e-4, 1e-5, 1e7)  # keyword-only
    with pytest.raises(TypeError):
        core.ShadingParams(min_distance=1e-4, ray_epsilon=1e-5)  # far has no default
    for bad, message in [(dict(min_distance=0.0), "min_distance"), (dict(ray_epsilon=-1.0), "ray_epsilon"),
                         (dict(far=float("nan")), "far"), (dict(vpl_clamp_distance=float("inf")), "vpl_clamp")]:
        kw = dict(min_distance=1e-4, ray_epsilon=1e-5, far=1e7) | bad
        with pytest.raises(ValueError, match=message):
            core.ShadingParams(**kw)


def test_cut_settings_are_required_and_checked(core):
    rng = np.random.default_rng(4)
    lights, _ = make_lights(core, 20, rng)
    tree = core.LightTree(lights, seed=1)
    pts = core.ShadingInput(*(np.tile(np.float32([0, 0, 1]), (2, 1)),) * 4)
    with pytest.raises(TypeError):
        core.Integrator.lightcuts(tree, pts, params(core))  # the defaults live in Python
    with pytest.raises(ValueError, match="error_ratio must be finite"):
        core.Integrator.lightcuts(tree, pts, params(core), error_ratio=-0.1, max_cut_size=10)
    with pytest.raises(ValueError, match="max_cut_size must be >= 1"):
        core.CornerCuts(tree, pts, params(core), error_ratio=0.02, max_cut_size=0)
    with pytest.raises(ValueError, match="threads must be >= 0"):
        core.Integrator.reference(lights, pts, params(core), threads=-1)
    assert core.thread_count(3) == 3 and core.thread_count(0) >= 1
    cc = core.CornerCuts(tree, pts, params(core), error_ratio=0.02, max_cut_size=10)
    assert isinstance(cc, core.Integrator)
    with pytest.raises(RuntimeError, match="not finished"):
        cc.visible_fraction()


def _drive(integ, tracer):
    while (b := integ.next_rays(700)) is not None:
        integ.set_visibility(~tracer.occluded(*b))
    return integ


def test_one_and_two_threads_give_bit_identical_results(core, addon):
    """Every binding runs its parallel work in a pool of `threads`: lightcuts, corner cuts
    and reconstruction cuts (and the tree they cut) must not depend on it."""
    rng = np.random.default_rng(9)
    lights, _ = make_lights(core, 300, rng)
    V = np.float32([[-0.5, -0.5, 0.3], [0.8, -0.5, 0.3], [0.8, 0.6, 0.3], [-0.5, 0.6, 0.3]])
    tracer = addon.tracer.Tracer(V, np.int32([[0, 1, 2], [0, 2, 3]]))
    g = np.stack(np.meshgrid(np.linspace(-1.5, 1.5, 12), np.linspace(-1.5, 1.5, 12)), -1).reshape(-1, 2)
    P = np.column_stack([g, np.zeros(len(g))]).astype(np.float32)
    N = np.tile(np.float32([0, 0, 1]), (len(P), 1))
    pts = core.ShadingInput(P, N, N, rng.uniform(0.1, 0.9, (len(P), 3)).astype(np.float32))
    m = len(P) - 13
    eyes = core.ShadingInput(P[:m] + np.float32([0.1, 0.1, 0]), N[:m], N[:m], np.full((m, 3), 0.5, np.float32))
    k = np.arange(m)
    corners = np.stack([k, k + 1, k + 12, k + 13], 1).astype(np.int64)
    weights = np.full(corners.shape, 0.25, np.float32)
    out = []
    for threads in (1, 2):
        tree = core.LightTree(lights, seed=3, threads=threads)
        lc = _drive(core.Integrator.lightcuts(tree, pts, params(core), error_ratio=0.02, max_cut_size=1000,
                                              threads=threads), tracer)
        cc = _drive(core.CornerCuts(tree, pts, params(core), error_ratio=0.02, max_cut_size=1000, threads=threads),
                    tracer)
        rc = _drive(core.ReconstructionCuts(tree, [cc], eyes, corners, weights, params(core), error_ratio=0.02,
                                            similarity=0.25, glossy_coherence=0.995, verify_fraction=0.1,
                                            max_cut_size=1000, threads=threads), tracer)
        out.append([tree.node_count, *lc.result(), lc.environment(), *cc.result(), cc.visible_fraction(),
                    *rc.result(), rc.decisions()])
    assert out[0][1].sum() > 0 and out[0][-1][:, 0].sum() > 0, "the scene must be lit and interpolate"
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)
