"""Why the light samples are Owen-scrambled Sobol pairs (core/src/sampler.rs), not R3 lattices:
the RMS error of the mean of n samples of three integrands on the unit square (smooth, a shadow
edge, both), over 4,000 randomisations each, for the two constructions (numpy re-implementations
of the same arithmetic: the R3 sequence's second and third dimensions with a random shift, as
the emitter sample used them; the first two Sobol dimensions with a nested uniform scramble of
the index and of each coordinate, Burley 2020).

    .venv/bin/python bench/sampler_quality.py      # about 10 s; prints a table
"""
import numpy as np

PHI3 = 1.2207440846057595
ALPHA = np.array([1 / PHI3, 1 / PHI3 ** 2, 1 / PHI3 ** 3])
M32 = np.uint64(0xFFFFFFFF)
rng = np.random.default_rng(1)


def r3_pairs(n, trials):
    shift = rng.random((trials, 1, 3))
    i = np.arange(n)[None, :, None]
    return np.mod(shift + i * ALPHA, 1.0)[..., 1:]


def reverse32(x):
    x = x.astype(np.uint64)
    r = np.zeros_like(x)
    for b in range(32):
        r |= ((x >> np.uint64(b)) & np.uint64(1)) << np.uint64(31 - b)
    return r


def sobol_dim1(i):
    i = i.astype(np.uint64).copy()
    v = np.full_like(i, 1 << 31)
    r = np.zeros_like(i)
    for _ in range(32):
        r ^= np.where(i & np.uint64(1), v, np.uint64(0))
        i >>= np.uint64(1)
        v ^= v >> np.uint64(1)
    return r


def laine_karras(x, seed):
    x = (x + seed) & M32
    for c in (0x6C50B47C, 0xB82F1E52, 0xC7AFE638, 0x8D22F6E6):
        x ^= (x * np.uint64(c)) & M32
    return x


def owen(x, seed):
    return reverse32(laine_karras(reverse32(x), seed))


def sobol_pairs(n, trials):
    i = np.broadcast_to(np.arange(n, dtype=np.uint64)[None, :], (trials, n))
    seeds = rng.integers(0, 2 ** 32, (trials, 3), dtype=np.uint64)
    shuffled = owen(i, seeds[:, 0:1])
    x = owen(reverse32(shuffled), seeds[:, 1:2])
    y = owen(sobol_dim1(shuffled), seeds[:, 2:3])
    return np.stack([x, y], -1).astype(np.float64) / 2 ** 32


def smooth(p):
    return 1.0 / (1.0 + (p[..., 0] - 0.3) ** 2 + (p[..., 1] - 0.6) ** 2)


def edge(p):
    return ((p[..., 0] * 0.7 + p[..., 1] * 0.4) < 0.6).astype(float)


def both(p):
    return smooth(p) * edge(p)


def main():
    print("| integrand | n | R3 RMS error | Owen-Sobol RMS error | ratio |")
    print("|---|---|---|---|---|")
    for name, f in (("smooth", smooth), ("edge", edge), ("smooth x edge", both)):
        truth = f(np.random.default_rng(0).random((4_000_000, 2))).mean()
        for n in (1, 4, 16, 64, 256):
            e = [np.sqrt(((f(gen(n, 4000)).mean(1) - truth) ** 2).mean()) for gen in (r3_pairs, sobol_pairs)]
            print(f"| {name} | {n} | {e[0]:.5f} | {e[1]:.5f} | {e[0] / e[1]:.2f} |")


if __name__ == "__main__":
    main()
