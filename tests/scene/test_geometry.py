"""``jaxvis.scene.geometry`` against independent float64 NumPy references, on special and
degenerate cases, and for its gradients (finite everywhere; central differences), ``vmap`` and
dtypes.

The references share no code with the kernels: a segment's distance to a convex set is sampled
densely along its parameter and refined by ternary search (the function is convex there), with
the point-segment and point-box distances written another way (perpendicular foot; clamping in
the frame of ``inv(T)``). Most checks run through three compiled programs (values and
gradients of all kernels at once, batched by a fixed chunk; one instance), so the file compiles
each once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    _np_least,
    np_random_transform,
    ref_box_box,
    ref_box_edges,
    ref_box_sd,
    ref_point_segment,
    ref_segment_box,
    ref_segment_segment,
)

from jaxvis import scene
from jaxvis.scene import geometry
from jaxvis.scene.scene import FAR_M

#: Each kernel and the names of its arguments in the shared input dicts.
KERNELS = {
    "point_segment_distance": (scene.point_segment_distance, ("x", "p0", "p1")),
    "segment_segment_distance": (scene.segment_segment_distance, ("p0", "p1", "q0", "q1")),
    "segment_capsule_margin": (scene.segment_capsule_margin, ("p0", "p1", "q0", "q1", "ra")),
    "segment_sphere_margin": (scene.segment_sphere_margin, ("p0", "p1", "x", "ra")),
    "capsule_capsule_margin": (scene.capsule_capsule_margin, ("p0", "p1", "ra", "q0", "q1", "rb")),
    "capsule_sphere_margin": (scene.capsule_sphere_margin, ("p0", "p1", "ra", "x", "rb")),
    "box_signed_distance": (scene.box_signed_distance, ("x", "T", "h")),
    "segment_box_margin": (scene.segment_box_margin, ("p0", "p1", "T", "h")),
    "capsule_box_margin": (scene.capsule_box_margin, ("p0", "p1", "ra", "T", "h")),
}
SHAPES = {"p0": (3,), "p1": (3,), "q0": (3,), "q1": (3,), "x": (3,), "ra": (), "rb": (), "T": (4, 4), "h": (3,)}
CHUNK = 256  # every batched call has this many cases (padded), so each program compiles once


def _values(inp):
    return {k: fn(*[inp[a] for a in args]) for k, (fn, args) in KERNELS.items()}


def _grads(inp):
    out = {}
    for k, (fn, args) in KERNELS.items():
        g = jax.grad(fn, argnums=tuple(range(len(args))))(*[inp[a] for a in args])
        out[k] = dict(zip(args, g))
    return out


VALUES = jax.jit(jax.vmap(_values))
GRADS = jax.jit(jax.vmap(_grads))
SINGLE = jax.jit(_values)


def _run(program, inp):
    """``program`` over a batch of any size, in chunks of ``CHUNK`` (the last padded)."""
    n = len(inp["p0"])
    pad = -n % CHUNK
    full = {k: np.concatenate([v, np.repeat(v[-1:], pad, axis=0)]) for k, v in inp.items()}
    outs = [program({k: v[i : i + CHUNK] for k, v in full.items()}) for i in range(0, n + pad, CHUNK)]
    return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n], *outs)


# --------------------------------------------------------------------------- inputs


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q * np.linalg.det(q)  # a proper rotation


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _random_inputs(rng, n, families=True):
    """Generic cases, with (``families``) those the closed forms must survive: one in 8 with
    nearly parallel segments, one in 8 with a very short one, one in 8 with the segment grazing a
    box face. Segments pierce the box or miss it in about equal numbers."""
    inp = {k: rng.uniform(-1.5, 1.5, size=(n, 3)) for k in ("p0", "p1", "q0", "q1")}
    inp["x"] = rng.uniform(-0.8, 0.8, size=(n, 3))  # inside the box about one time in five
    inp["ra"], inp["rb"] = rng.uniform(0.01, 0.5, size=n), rng.uniform(0.01, 0.5, size=n)
    inp["T"] = np.stack([_pose(_rotation(rng), rng.uniform(-0.5, 0.5, 3)) for _ in range(n)])
    inp["h"] = rng.uniform(0.1, 1.0, size=(n, 3))
    fam = np.arange(n) % 8 if families else np.full(n, -1)
    near = fam == 0  # q nearly parallel to p (within ~1e-6 rad)
    inp["q1"][near] = inp["q0"][near] + (inp["p1"] - inp["p0"])[near] * rng.uniform(0.3, 2.0, (near.sum(), 1))
    inp["q1"][near] += rng.normal(scale=1e-6, size=(near.sum(), 3))
    short = fam == 1  # a 1e-4 m segment
    inp["p1"][short] = inp["p0"][short] + rng.normal(scale=1e-4, size=(short.sum(), 3))
    for i in np.flatnonzero(fam == 2):  # along a box axis (within ~3e-5 rad), 2 mm from a face
        k, j = rng.permutation(3)[:2]
        h, y0 = inp["h"][i], rng.uniform(-1, 1, 3) * inp["h"][i]
        y0[j] = rng.choice([-1, 1]) * (h[j] + rng.uniform(-2e-3, 2e-3))
        y0[k] = -1.5 * h[k]
        y1 = y0 + 3 * h[k] * (np.eye(3)[k] + rng.normal(scale=3e-5, size=3))
        R, t = inp["T"][i, :3, :3], inp["T"][i, :3, 3]
        inp["p0"][i], inp["p1"][i] = R @ y0 + t, R @ y1 + t
    return inp


def _inputs(cases):
    """Cases (dicts of some inputs) as one input dict; what a case leaves out gets a default."""
    default = {"p0": np.zeros(3), "p1": np.ones(3), "q0": np.array([0.0, 1.0, 0.0]), "q1": np.array([1.0, 0.0, 1.0]),
               "x": np.array([0.3, -0.2, 0.1]), "ra": 0.1, "rb": 0.2, "T": np.eye(4), "h": np.ones(3)}
    return {k: np.stack([np.asarray(c.get(k, default[k]), float) for c in cases]) for k in SHAPES}


# --------------------------------------------------------------------------- references (NumPy)


# --------------------------------------------------------------------------- accuracy


@pytest.fixture(scope="module")
def random_cases():
    inp = _random_inputs(np.random.default_rng(20240611), CHUNK)
    return inp, _run(VALUES, inp)


def test_segment_segment_matches_the_dense_reference(random_cases):
    inp, out = random_cases
    grid, refined = ref_segment_segment(inp["p0"], inp["p1"], inp["q0"], inp["q1"])
    got = out["segment_segment_distance"]
    # The grid's least value is an upper bound, above the true one by at most |p1 - p0| dt / 2
    # (the distance is |p1 - p0|-Lipschitz in s); refined, the reference is good to ~1e-15 m.
    slack = np.linalg.norm(inp["p1"] - inp["p0"], axis=1) / 2000 / 2
    assert np.all(got <= grid + 1e-12)
    assert np.all(grid - got <= slack + 1e-12)
    np.testing.assert_allclose(got, refined, rtol=0, atol=1e-13)


def test_segment_segment_is_symmetric(random_cases):
    inp, out = random_cases
    swapped = dict(inp, p0=inp["q1"], p1=inp["q0"], q0=inp["p1"], q1=inp["p0"])
    np.testing.assert_allclose(_run(VALUES, swapped)["segment_segment_distance"], out["segment_segment_distance"],
                               rtol=0, atol=1e-12)


def test_point_segment_and_the_sphere_and_capsule_margins_match_the_references(random_cases):
    inp, out = random_cases
    ps = ref_point_segment(inp["x"], inp["p0"], inp["p1"])
    ss = out["segment_segment_distance"]
    np.testing.assert_allclose(out["point_segment_distance"], ps, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["segment_sphere_margin"], ps - inp["ra"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["capsule_sphere_margin"], ps - inp["ra"] - inp["rb"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["segment_capsule_margin"], ss - inp["ra"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["capsule_capsule_margin"], ss - inp["ra"] - inp["rb"], rtol=0, atol=1e-15)


def test_box_signed_distance_matches_the_reference(random_cases):
    inp, out = random_cases
    ref = ref_box_sd(inp["x"], inp["T"], inp["h"])
    assert 0.1 < np.mean(ref < 0) < 0.9  # both sides are exercised
    np.testing.assert_allclose(out["box_signed_distance"], ref, rtol=0, atol=1e-12)


def test_segment_box_margin_matches_the_dense_reference(random_cases):
    inp, out = random_cases
    grid, refined = ref_segment_box(inp["p0"], inp["p1"], inp["T"], inp["h"])
    got = out["segment_box_margin"]
    assert 0.2 < np.mean(refined < 0) < 0.8  # piercing and missing segments both
    # Grid: an upper bound, above by at most |p1 - p0| dt / 2 (the signed distance is 1-Lipschitz).
    slack = np.linalg.norm(inp["p1"] - inp["p0"], axis=1) / 20000 / 2
    assert np.all(got <= grid + 1e-12)
    assert np.all(grid - got <= slack + 1e-12)
    # Refined (~1e-15 m in t's bracket): the kernel's claimed accuracy, 1e-13 m.
    np.testing.assert_allclose(got, refined, rtol=0, atol=1e-13)
    np.testing.assert_allclose(out["capsule_box_margin"], got - inp["ra"], rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- special cases

r2, r3 = np.sqrt(2.0), np.sqrt(3.0)
#: (name, inputs, kernel, expected value)
SEGMENT_CASES = [
    ("parallel, overlapping", dict(p0=[0, 0, 0], p1=[2, 0, 0], q0=[1, 1, 0], q1=[3, 1, 0]), 1.0),
    ("parallel, disjoint", dict(p0=[0, 0, 0], p1=[1, 0, 0], q0=[2, 1, 0], q1=[3, 1, 0]), r2),
    ("antiparallel, disjoint", dict(p0=[0, 0, 0], p1=[1, 0, 0], q0=[3, 1, 0], q1=[2, 1, 0]), r2),
    ("parallel, one within the other", dict(p0=[0, 0, 0], p1=[4, 0, 0], q0=[1, 0, 2], q1=[2, 0, 2]), 2.0),
    ("nearly parallel (1e-9 rad)", dict(p0=[0, 0, 0], p1=[1, 0, 0], q0=[0, 0.5, 0], q1=[1, 0.5 + 1e-9, 0]), 0.5),
    ("collinear, overlapping", dict(p0=[0, 0, 0], p1=[2, 0, 0], q0=[1, 0, 0], q1=[3, 0, 0]), 0.0),
    ("collinear, disjoint", dict(p0=[0, 0, 0], p1=[2, 0, 0], q0=[3, 0, 0], q1=[5, 0, 0]), 1.0),
    ("crossing", dict(p0=[-1, 0, 0], p1=[1, 0, 0], q0=[0, -1, 0], q1=[0, 1, 0]), 0.0),
    ("skew, interiors closest", dict(p0=[-1, 0, 0], p1=[1, 0, 0], q0=[0, -1, 1], q1=[0, 1, 1]), 1.0),
    ("skew, an endpoint closest", dict(p0=[-1, 0, 0], p1=[1, 0, 0], q0=[2, -1, 1], q1=[2, 1, 1]), r2),
    ("touching at endpoints", dict(p0=[0, 0, 0], p1=[1, 0, 0], q0=[1, 0, 0], q1=[1, 1, 0]), 0.0),
    ("p a point", dict(p0=[0, 0, 1], p1=[0, 0, 1], q0=[-1, 0, 0], q1=[1, 0, 0]), 1.0),
    ("q a point", dict(p0=[-1, 0, 0], p1=[1, 0, 0], q0=[3, 0, 0], q1=[3, 0, 0]), 2.0),
    ("both points", dict(p0=[0, 0, 0], p1=[0, 0, 0], q0=[1, 2, 2], q1=[1, 2, 2]), 3.0),
    ("both the same point", dict(p0=[1, 1, 1], p1=[1, 1, 1], q0=[1, 1, 1], q1=[1, 1, 1]), 0.0),
    ("far away", dict(p0=[0, 0, 0], p1=[1, 0, 0], q0=[100, 100, 100], q1=[101, 100, 100]), np.sqrt(99**2 + 2e4)),
]
POINT_CASES = [
    ("on the segment", dict(x=[0.5, 0, 0], p0=[0, 0, 0], p1=[1, 0, 0]), 0.0),
    ("beside it", dict(x=[0.5, 2, 0], p0=[0, 0, 0], p1=[1, 0, 0]), 2.0),
    ("beyond an end", dict(x=[4, 4, 0], p0=[0, 0, 0], p1=[1, 0, 0]), 5.0),
    ("a point segment", dict(x=[1, 2, 2], p0=[0, 0, 0], p1=[0, 0, 0]), 3.0),
    ("all one point", dict(x=[1, 1, 1], p0=[1, 1, 1], p1=[1, 1, 1]), 0.0),
]
_d = np.array([1.0, 1.0, 1.0]) / r3  # the corner's diagonal
BOX_CASES = [
    ("entirely inside", dict(p0=[-0.5, 0.2, 0], p1=[0.5, 0.2, 0], h=[1, 2, 3]), -1.0),
    ("inside, off centre", dict(p0=[0.5, 0.5, 0.2], p1=[0.5, 0.6, 0.2]), -0.5),
    ("piercing two opposite faces", dict(p0=[-3, 0.5, 0.5], p1=[3, 0.5, 0.5]), -0.5),
    ("piercing two adjacent faces", dict(p0=[1.5, 0, 0], p1=[0, 1.5, 0]), -0.25),
    ("one end inside", dict(p0=[0, 0, 0], p1=[3, 0, 0]), -1.0),
    ("touching a corner", dict(p0=[2, 0, 1], p1=[0, 2, 1]), 0.0),
    ("passing a corner", dict(p0=[2, 0, 1] + 0.1 * _d, p1=[0, 2, 1] + 0.1 * _d), 0.1),
    ("an end at a corner", dict(p0=[1, 1, 1], p1=[2, 3, 4]), 0.0),
    ("along an edge, outside", dict(p0=[1.5, 1.5, -5], p1=[1.5, 1.5, 5]), np.sqrt(0.5)),
    ("over a face", dict(p0=[-3, 0, 1.2], p1=[3, 0, 1.2]), 0.2),
    ("lying in a face", dict(p0=[-3, 0, 1], p1=[3, 0, 1]), 0.0),
    ("far away", dict(p0=[10, 0, 0], p1=[10, 5, 0]), 9.0),
    ("far from a corner", dict(p0=[5, 5, 5], p1=[6, 6, 7]), 4 * r3),
    ("a point inside", dict(p0=[0.2, 0.1, 0], p1=[0.2, 0.1, 0]), -0.8),
    ("a point outside", dict(p0=[2, 3, 0], p1=[2, 3, 0]), np.sqrt(5.0)),
    ("a point box", dict(p0=[-1, 1, 0], p1=[1, 1, 0], h=[0, 0, 0]), 1.0),
    ("a flat box, crossed", dict(p0=[0, 0, -1], p1=[0, 0, 1], h=[1, 1, 0]), 0.0),
]


def _posed(case, rng):
    """The case moved, box and segment, by one rigid transform: the margin must not change."""
    T = _pose(_rotation(rng), rng.uniform(-2, 2, 3))
    move = lambda p: T[:3, :3] @ np.asarray(p, float) + T[:3, 3]
    return dict(case, p0=move(case["p0"]), p1=move(case["p1"]), T=T)


def _special_inputs():
    rng = np.random.default_rng(7)
    cases, expect = [], []
    for _, c, v in SEGMENT_CASES:
        cases.append(c)
        expect.append(("segment_segment_distance", v))
    for _, c, v in POINT_CASES:
        cases.append(c)
        expect.append(("point_segment_distance", v))
    for _, c, v in BOX_CASES:
        cases += [c, _posed(c, rng)]
        expect += [("segment_box_margin", v)] * 2
    return _inputs(cases), expect


@pytest.fixture(scope="module")
def special():
    inp, expect = _special_inputs()
    return inp, expect, _run(VALUES, inp), _run(GRADS, inp)


def test_special_cases_have_their_exact_values(special):
    inp, expect, out, _ = special
    names = [n for n, _, _ in SEGMENT_CASES] + [n for n, _, _ in POINT_CASES]
    names += [f"{n}{s}" for n, _, _ in BOX_CASES for s in ("", ", posed")]
    bad = [(n, k, out[k][i], v) for i, (n, (k, v)) in enumerate(zip(names, expect)) if abs(out[k][i] - v) > 1e-12]
    assert not bad


def test_margins_at_crossing_are_minus_the_radii(special):
    inp, expect, out, grads = special
    i = [n for n, _, _ in SEGMENT_CASES].index("crossing")
    assert out["segment_capsule_margin"][i] == -inp["ra"][i]
    assert out["capsule_capsule_margin"][i] == -inp["ra"][i] - inp["rb"][i]
    # At distance exactly 0 the documented gradient: 0 in the points, -1 in each radius.
    g = grads["capsule_capsule_margin"]
    assert all(np.all(g[a][i] == 0.0) for a in ("p0", "p1", "q0", "q1"))
    assert g["ra"][i] == -1.0 and g["rb"][i] == -1.0


def test_a_point_segment_gives_the_box_signed_distance(random_cases):
    inp, _ = random_cases
    point = dict(inp, p1=inp["p0"], x=inp["p0"])
    out = _run(VALUES, point)
    np.testing.assert_allclose(out["segment_box_margin"], out["box_signed_distance"], rtol=0, atol=1e-15)


def test_the_depth_grows_as_the_segment_goes_deeper():
    # A segment slid into the box along -z: the margin falls with the depth, continuously.
    z = np.linspace(1.5, -0.2, 69)  # 1.5 m above the top face (h_z = 1) to 0.2 m below the centre
    cases = [dict(p0=[-3, 0.1, zi], p1=[3, 0.1, zi], h=[1.0, 0.6, 1.0]) for zi in z]
    got = _run(VALUES, _inputs(cases))["segment_box_margin"]
    want = np.where(z > 1, z - 1, -np.minimum(1 - np.abs(z), 0.5))  # depth limited by the y faces
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.all(np.diff(got[z >= 0.5]) < 0)  # z falls along the array


# --------------------------------------------------------------------------- gradients


def _all_finite(tree):
    return all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(tree))


def test_gradients_are_finite_on_random_and_degenerate_cases(random_cases, special):
    inp, _ = random_cases
    assert _all_finite(_run(GRADS, inp))
    assert _all_finite(special[3])
    assert _all_finite(special[2])


def test_gradients_agree_with_central_differences():
    rng = np.random.default_rng(99)
    n, step = 48, 1e-6
    inp = _random_inputs(rng, n, families=False)  # generic: no kink within a step of a case
    keys = list(SHAPES)
    sizes = [int(np.prod(SHAPES[k])) for k in keys]
    flat = np.concatenate([inp[k].reshape(n, -1) for k in keys], axis=1)  # (n, 36)
    m = flat.shape[1]
    plus = flat[:, None, :] + step * np.eye(m)  # (n, m, m)
    minus = flat[:, None, :] - step * np.eye(m)

    def unflatten(x):
        parts = np.split(x, np.cumsum(sizes)[:-1], axis=-1)
        return {k: p.reshape(p.shape[:-1] + SHAPES[k]) for k, p in zip(keys, parts)}

    both = unflatten(np.concatenate([plus, minus]).reshape(-1, m))
    vals = _run(VALUES, both)
    grads = _run(GRADS, inp)
    base = _run(VALUES, inp)
    assert np.sum(base["segment_box_margin"] < 0) >= 8  # the depth's gradient is exercised
    offsets = dict(zip(keys, np.cumsum([0] + sizes[:-1])))
    for name, (_, args) in KERNELS.items():
        v = vals[name].reshape(2, n, m)
        fd = (v[0] - v[1]) / (2 * step)  # (n, m)
        for a in args:
            o, s = offsets[a], int(np.prod(SHAPES[a]))
            g = grads[name][a].reshape(n, s)
            np.testing.assert_allclose(g, fd[:, o : o + s], rtol=1e-5, atol=1e-7, err_msg=f"{name} d/d{a}")
        others = [offsets[a] + j for a in keys if a not in args for j in range(int(np.prod(SHAPES[a])))]
        assert np.all(fd[:, others] == 0.0), name


# --------------------------------------------------------------------------- vmap and dtypes


def test_vmap_equals_the_per_case_loop(random_cases):
    inp, out = random_cases
    for i in range(64):
        one = SINGLE({k: v[i] for k, v in inp.items()})
        for k in KERNELS:
            np.testing.assert_allclose(one[k], out[k][i], rtol=1e-14, atol=1e-14, err_msg=k)


def test_vmap_over_a_single_argument(random_cases):
    inp, out = random_cases
    i = 3
    fixed = {k: v[i] for k, v in inp.items()}

    @jax.jit
    def over_one(inp):
        res = {}
        for a in ("p0", "T"):
            axes = tuple(0 if b == a else None for b in ("p0", "p1", "T", "h"))
            args = [inp[b] if b == a else fixed[b] for b in ("p0", "p1", "T", "h")]
            res["box_" + a] = jax.vmap(scene.segment_box_margin, in_axes=axes)(*args)
        axes = (None, None, 0, None, None, None)
        res["caps_ra"] = jax.vmap(scene.capsule_capsule_margin, in_axes=axes)(
            fixed["p0"], fixed["p1"], inp["ra"], fixed["q0"], fixed["q1"], fixed["rb"])
        return res

    res = over_one({k: v[:16] for k, v in inp.items()})
    for a in ("p0", "T"):
        want = _run(VALUES, dict({k: np.repeat(v[i : i + 1], 16, axis=0) for k, v in inp.items()}, **{a: inp[a][:16]}))
        np.testing.assert_allclose(res["box_" + a], want["segment_box_margin"], rtol=1e-14, atol=1e-14)
    ss = out["segment_segment_distance"][i]
    np.testing.assert_allclose(res["caps_ra"], ss - inp["ra"][:16] - inp["rb"][i], rtol=0, atol=1e-15)


def test_float32_in_float32_out_and_float64_in_float64_out(random_cases):
    inp, out64 = random_cases
    out32 = _run(VALUES, {k: v.astype(np.float32) for k, v in inp.items()})
    for k in KERNELS:
        assert out32[k].dtype == np.float32, k
        assert out64[k].dtype == np.float64, k
        # float32 keeps ~3e-7 m at this scale, the families included (a segment grazing a face
        # once lost 2e-5 m to a rounded derivative sign).
        np.testing.assert_allclose(out32[k], out64[k], rtol=0, atol=2e-6, err_msg=k)


def test_float32_gradients_are_float32_and_finite():
    p0, p1 = jnp.asarray([-2.0, 0.3, 0.2], jnp.float32), jnp.asarray([2.0, 0.1, -0.1], jnp.float32)
    q0, q1 = jnp.asarray([0.0, -1.0, 0.5], jnp.float32), jnp.asarray([0.1, 1.0, 0.4], jnp.float32)
    T, h = jnp.eye(4, dtype=jnp.float32), jnp.asarray([1.0, 0.5, 0.5], jnp.float32)
    r = jnp.float32(0.1)

    def margins(p0, p1, q0, q1, T, h):  # one program: eager, a box gradient takes seconds
        return geometry.capsule_box_margin(p0, p1, r, T, h) + geometry.capsule_capsule_margin(p0, p1, r, q0, q1, r)

    g = jax.jit(jax.grad(margins, argnums=tuple(range(6))))(p0, p1, q0, q1, T, h)
    assert all(x.dtype == jnp.float32 for x in g) and _all_finite(g)
    # A Python float radius keeps float32 (it is weakly typed); float64 anywhere widens.
    assert jax.eval_shape(geometry.capsule_capsule_margin, p0, p1, 0.1, q0, q1, 0.2).dtype == jnp.float32
    assert jax.eval_shape(geometry.capsule_capsule_margin, p0, p1, jnp.float64(0.1), q0, q1, 0.2).dtype == jnp.float64


# --------------------------------------------------------------------------- box against box

BOX_BOX = jax.jit(jax.vmap(scene.box_box_margin))
BOX_BOX_GRAD = jax.jit(jax.vmap(jax.grad(scene.box_box_margin, argnums=(0, 1, 2, 3))))


def _box_pairs(rng, n):
    """Random pairs of posed boxes (a third to a half overlapping), with the families the test
    must survive: one in 8 with the same orientation (every edge of one parallel to three of the
    other's: the cross axes degenerate), one in 8 turned 1e-6 rad from that, one in 8 with a face
    2 mm from the other's face and parallel to it."""
    Ta = np.stack([_pose(_rotation(rng), rng.uniform(-0.3, 0.3, 3)) for _ in range(n)])
    Tb = np.stack([_pose(_rotation(rng), rng.uniform(-0.3, 0.3, 3)) for _ in range(n)])
    ha, hb = rng.uniform(0.02, 0.3, (n, 3)), rng.uniform(0.02, 0.3, (n, 3))
    fam = np.arange(n) % 8
    for i in np.flatnonzero(fam == 0):
        Tb[i, :3, :3] = Ta[i, :3, :3]
    for i in np.flatnonzero(fam == 1):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        Tb[i, :3, :3] = Ta[i, :3, :3] @ (np.eye(3) + 1e-6 * K)
        Tb[i, :3, :3] = np.linalg.qr(Tb[i, :3, :3])[0] * np.sign(np.diag(np.linalg.qr(Tb[i, :3, :3])[1]))
    for i in np.flatnonzero(fam == 2):  # b's face parallel to a's +x face, 2 mm out
        Tb[i, :3, :3] = Ta[i, :3, :3]
        shift = np.array([ha[i, 0] + hb[i, 0] + 2e-3, *rng.uniform(-0.1, 0.1, 2)])
        Tb[i, :3, 3] = Ta[i, :3, 3] + Ta[i, :3, :3] @ shift
    return Ta, ha, Tb, hb


@pytest.fixture(scope="module")
def box_pairs():
    Ta, ha, Tb, hb = _box_pairs(np.random.default_rng(4242), 192)
    ref = np.array([ref_box_box(*x) for x in zip(Ta, ha, Tb, hb)])
    return (Ta, ha, Tb, hb), ref


def test_box_box_margin_matches_the_reference(box_pairs):
    (Ta, ha, Tb, hb), ref = box_pairs
    got = np.asarray(BOX_BOX(Ta, ha, Tb, hb))
    apart = ref > 0
    assert 40 <= apart.sum() <= len(ref) - 40  # both signs, in numbers
    np.testing.assert_allclose(got[apart], ref[apart], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[~apart], ref[~apart], rtol=0, atol=1e-12)
    # the families: the parallel faces 2 mm apart are exactly that
    np.testing.assert_allclose(got[2::8], 2e-3, rtol=0, atol=1e-12)


def test_box_box_penetration_is_the_least_overlap_over_all_directions(box_pairs):
    """Where the boxes overlap, minus the margin is the shortest translation that separates them:
    the least over all unit directions of the overlap of their projections. Sampled on 20,000
    directions (independent of the 15 axes), that least is an upper bound within ~1 % of size."""
    (Ta, ha, Tb, hb), ref = box_pairs
    got = np.asarray(BOX_BOX(Ta, ha, Tb, hb))
    u = np.random.default_rng(5).normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for i in np.flatnonzero(ref <= 0)[:40]:
        ca = ref_box_edges(Ta[i], ha[i]).reshape(-1, 3) @ u.T
        cb = ref_box_edges(Tb[i], hb[i]).reshape(-1, 3) @ u.T
        overlap = np.minimum(ca.max(0) - cb.min(0), cb.max(0) - ca.min(0)).min()
        assert -got[i] <= overlap + 1e-12
        assert overlap + got[i] <= 0.02 * max(ha[i].max(), hb[i].max())


def test_box_box_margin_is_symmetric(box_pairs):
    """Swapping the boxes swaps whose edges and whose vertices are searched: the same value."""
    (Ta, ha, Tb, hb), _ = box_pairs
    np.testing.assert_allclose(np.asarray(BOX_BOX(Ta, ha, Tb, hb)), np.asarray(BOX_BOX(Tb, hb, Ta, ha)),
                               rtol=0, atol=1e-12)


def _turned(T, w, v, eps):
    """``T`` moved by ``eps`` along the twist ``(w, v)``: turned by ``exp(eps [w]x)`` on the left
    about its centre, shifted by ``eps v`` (Rodrigues in float64)."""
    theta = eps * np.linalg.norm(w)
    k = w / np.linalg.norm(w)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    out = T.copy()
    out[:3, :3] = (np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K) @ T[:3, :3]
    out[:3, 3] += eps * v
    return out


@pytest.mark.slow
def test_box_box_gradients_agree_with_central_differences():
    """Along rotations and shifts of either box and changes of its size (the poses stay rigid:
    off SO(3) the 20 candidates' formulas, equal on it, part, and so do their gradients)."""
    Ta, ha, Tb, hb = _box_pairs(np.random.default_rng(17), 64)
    keep = np.arange(64) % 8 >= 3  # generic cases: no kink within a step
    Ta, ha, Tb, hb = Ta[keep], ha[keep], Tb[keep], hb[keep]
    n = len(Ta)
    g = [np.asarray(x) for x in BOX_BOX_GRAD(Ta, ha, Tb, hb)]
    assert _all_finite(g)
    rng, step = np.random.default_rng(3), 1e-6
    for _ in range(4):
        w, v, dh = rng.normal(size=(2, n, 3)), rng.normal(size=(2, n, 3)), rng.normal(size=(2, n, 3))
        moved = []
        for sign in (1.0, -1.0):
            A = np.stack([_turned(Ta[i], w[0, i], v[0, i], sign * step) for i in range(n)])
            B = np.stack([_turned(Tb[i], w[1, i], v[1, i], sign * step) for i in range(n)])
            moved.append(np.asarray(BOX_BOX(A, ha + sign * step * dh[0], B, hb + sign * step * dh[1])))
        fd = (moved[0] - moved[1]) / (2 * step)
        directional = 0.0
        for k, (T, wk, vk) in enumerate(((Ta, w[0], v[0]), (Tb, w[1], v[1]))):
            dT = np.zeros_like(T)
            dT[:, :3, :3] = np.cross(wk[:, :, None], T[:, :3, :3], axis=1)  # [w]x R, column by column
            dT[:, :3, 3] = vk
            directional = directional + np.sum(g[2 * k] * dT, axis=(1, 2)) + np.sum(g[2 * k + 1] * dh[k], axis=1)
        np.testing.assert_allclose(directional, fd, rtol=1e-5, atol=1e-7)


def test_box_box_float32_within_rounding_of_float64(box_pairs):
    (Ta, ha, Tb, hb), _ = box_pairs
    got64 = np.asarray(BOX_BOX(Ta, ha, Tb, hb))
    got32 = np.asarray(BOX_BOX(*(x.astype(np.float32) for x in (Ta, ha, Tb, hb))))
    assert got32.dtype == np.float32
    generic = np.arange(len(got64)) % 8 >= 2
    np.testing.assert_allclose(got32[generic], got64[generic], rtol=0, atol=2e-6)
    # Edges within sqrt(eps) rad of parallel get no axis of their own: off by at most ~sqrt(eps)
    # times the boxes' size (geometry._box_sat), and never on the unsafe side by more.
    np.testing.assert_allclose(got32[~generic], got64[~generic], rtol=0, atol=3e-4)


# --------------------------------------------------------------------------- a scene's margins


def test_scene_segment_and_capsule_margins_match_the_reference():
    """``scene.segment_margin`` (the least over a scene's boxes, spheres and capsules) and
    ``scene.capsule_margin`` (less the radius, and the table top) against the per-obstacle
    float64 references; an empty scene gives ``FAR_M``, and the table alone below it."""
    rng = np.random.default_rng(11)
    cell = scene.Scene.create(
        boxes=[(np_random_transform(rng, 0.3), rng.uniform(0.05, 0.3, 3)) for _ in range(3)],
        spheres=[(rng.uniform(-0.3, 0.3, 3), 0.08)],
        capsules=[(rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3), 0.05)],
        table_z=-0.35, dtype=np.float64)
    K, radius = 200, 0.04
    a, b = rng.uniform(-0.5, 0.5, (K, 3)), rng.uniform(-0.5, 0.5, (K, 3))
    seg = np.asarray(jax.jit(jax.vmap(scene.segment_margin, in_axes=(None, 0, 0)))(cell, a, b))
    want = _np_least(a, b, cell, 0.0, 2001)
    assert 0.2 < np.mean(want < 0) < 0.8  # segments through obstacles and clear of them
    np.testing.assert_allclose(seg, want, rtol=0, atol=1e-12)
    cap = np.asarray(jax.jit(jax.vmap(scene.capsule_margin, in_axes=(None, 0, 0, None)))(cell, a, b, radius))
    table = np.minimum(a[:, 2], b[:, 2]) - radius - (-0.35)
    assert np.any(table < want - radius)  # the table binds for some
    np.testing.assert_allclose(cap, np.minimum(want - radius, table), rtol=0, atol=1e-12)
    empty = scene.Scene.create(dtype=np.float64)
    assert float(scene.segment_margin(empty, a[0], b[0])) == FAR_M
    bare_table = scene.Scene.create(table_z=-0.35, dtype=np.float64)
    assert float(scene.capsule_margin(bare_table, a[0], b[0], radius)) == pytest.approx(table[0], abs=1e-15)
