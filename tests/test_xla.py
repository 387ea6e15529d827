"""The XLA-CPU rules of ``jaxvis._xla``: the fast kernels against float64 references, and the
structure the hot paths depend on, pinned (a lost ``keep``, a reintroduced small matmul or a
transcendental call where a polynomial was fails here, not only in a benchmark)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxvis as jv
from jaxvis import _xla

# --------------------------------------------------------------------------- rule 5: the polynomials


@pytest.mark.parametrize("lim, n", [(4 * np.pi, 400_001), (1.0e4, 400_001), (1e-3, 10_001)])
def test_sincos_float32_against_float64(lim, n):
    x = np.linspace(-lim, lim, n).astype(np.float32)
    s, c = _xla.sincos(jnp.asarray(x))
    assert s.dtype == jnp.float32 and c.dtype == jnp.float32
    xd = x.astype(np.float64)  # the exact value of each float32 input
    assert np.abs(np.asarray(s, np.float64) - np.sin(xd)).max() < 5e-7
    assert np.abs(np.asarray(c, np.float64) - np.cos(xd)).max() < 5e-7


def test_sincos_float32_special_points():
    x = np.float32([0.0, np.pi / 2, np.pi, -np.pi, 2 * np.pi, 1e-20, -1e-20])
    s, c = _xla.sincos(jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(s, np.float64), np.sin(x.astype(np.float64)), atol=5e-7)
    np.testing.assert_allclose(np.asarray(c, np.float64), np.cos(x.astype(np.float64)), atol=5e-7)
    assert float(s[0]) == 0.0 and float(c[0]) == 1.0


def test_sincos_float64_is_exact():
    x = np.linspace(-1e3, 1e3, 100_001)
    s, c = _xla.sincos(jnp.asarray(x))
    assert s.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(s), np.sin(x), atol=1e-15, rtol=0)
    np.testing.assert_allclose(np.asarray(c), np.cos(x), atol=1e-15, rtol=0)


def _atan2_grids():
    g = np.linspace(-3.0, 3.0, 1201)  # contains exact 0 in both axes
    Y, X = np.meshgrid(g, g)
    th = np.linspace(-np.pi, np.pi, 100_001)
    polar = [(r * np.sin(th), r * np.cos(th)) for r in (1e-20, 1e-3, 1.0, 1e3, 1e20)]
    ys = np.concatenate([Y.ravel()] + [p[0] for p in polar])
    xs = np.concatenate([X.ravel()] + [p[1] for p in polar])
    return ys, xs


def test_atan2_float32_against_float64():
    ys, xs = _atan2_grids()
    y32, x32 = ys.astype(np.float32), xs.astype(np.float32)
    keep = ~((y32 == 0) & np.signbit(y32))  # negative zero aside
    y32, x32 = y32[keep], x32[keep]
    out = _xla.atan2(jnp.asarray(y32), jnp.asarray(x32))
    assert out.dtype == jnp.float32
    ref = np.arctan2(y32.astype(np.float64), x32.astype(np.float64))
    assert np.abs(np.asarray(out, np.float64) - ref).max() < 5e-7
    assert ((x32 == 0) & (y32 != 0)).sum() > 100 and ((y32 == 0) & (x32 != 0)).sum() > 100


def test_atan2_float32_axes_and_origin():
    y = np.float32([0, 0, 1, -1, 0, 2.5, -2.5, 0])
    x = np.float32([1, -1, 0, 0, 0, 0, 0, 3.0])
    out = np.asarray(_xla.atan2(jnp.asarray(y), jnp.asarray(x)), np.float64)
    np.testing.assert_allclose(out, [0, np.pi, np.pi / 2, -np.pi / 2, 0, np.pi / 2, -np.pi / 2, 0], atol=2e-7)


def test_atan2_float64_is_exact():
    ys, xs = _atan2_grids()
    out = _xla.atan2(jnp.asarray(ys), jnp.asarray(xs))
    assert out.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(out), np.arctan2(ys, xs), atol=1e-15, rtol=0)


def test_arccos_float32_and_float64():
    x = np.linspace(-1, 1, 20_001)
    np.testing.assert_allclose(np.asarray(_xla.arccos(jnp.asarray(x))), np.arccos(x), atol=1e-15)
    x32 = x.astype(np.float32)
    out = np.asarray(_xla.arccos(jnp.asarray(x32)), np.float64)
    assert _xla.arccos(jnp.asarray(x32)).dtype == jnp.float32
    # near +-1 arccos is ill-conditioned; sqrt(1 - x^2) in float32 costs ~sqrt(eps)
    assert np.abs(out - np.arccos(x32.astype(np.float64))).max() < 1e-3
    inner = np.abs(x32) < 0.9
    assert np.abs(out - np.arccos(x32.astype(np.float64)))[inner].max() < 1e-6


# --------------------------------------------------------------------------- the structure, pinned

R32 = jv.robots.crs_a465(dtype=jnp.float32)
CAM32 = jv.cameras.xc_hr70(dtype=jnp.float32)


def _count(jaxpr, names=("sin", "cos", "atan2", "dot_general", "div", "concatenate")) -> dict:
    """Primitive counts of a jaxpr, sub-jaxprs (scan bodies, pjit) included."""
    out = dict.fromkeys(names, 0)

    def walk(jp):
        for e in jp.eqns:
            if e.primitive.name in out:
                out[e.primitive.name] += 1
            for p in e.params.values():
                for sub in p if isinstance(p, (list, tuple)) else [p]:
                    inner = getattr(sub, "jaxpr", sub)
                    inner = getattr(inner, "jaxpr", inner)
                    if hasattr(inner, "eqns"):
                        walk(inner)

    walk(jaxpr)
    return out


def _scan_body(jaxpr):
    bodies = [e.params["jaxpr"].jaxpr for e in jaxpr.eqns if e.primitive.name == "scan"]
    assert len(bodies) == 1
    return bodies[0]


def test_float32_hot_paths_use_the_polynomials_and_no_small_matmuls():
    """Rules 1 and 5: FK, visibility and IK in float32 contain no sin/cos/atan2 calls (the
    polynomials instead), no dot_general and no stacked per-sample arrays."""
    q = jnp.zeros(6, jnp.float32)
    T = jnp.eye(4, dtype=jnp.float32)
    cases = {
        "fk": jax.make_jaxpr(jv.fk)(R32, q),
        "visibility": jax.make_jaxpr(jv.visibility_margin)(R32, CAM32, T, T.at[2, 3].set(0.4),
                                                           jv.target.paper_cube(jnp.float32), q, 10.0),
        "ik": jax.make_jaxpr(lambda T: jv.ik(R32, T))(jv.fk(R32, q)),
    }
    for name, jp in cases.items():
        c = _count(jp.jaxpr)
        assert c["sin"] == c["cos"] == c["atan2"] == 0, (name, c)
        assert c["dot_general"] == 0, (name, c)
    assert _count(cases["visibility"].jaxpr)["concatenate"] == 0


def test_the_kept_values_are_still_kept():
    """Rule 3: every ``keep`` is one divide by a runtime one. The counts below are the kept values
    (plus the few real divides) of one servo step and of one IK solve; a change that loses keeps
    changes them. If you changed them on purpose, measure ``jaxvis bench`` (robot servo, ik)
    before and after, and update the counts with the figures in the commit."""
    _, _, sc, _ = jv.scenarios.paper(dtype=jnp.float32)  # the frozen scenario: nothing to compile
    servo = jax.make_jaxpr(lambda s: jv.servo(R32, CAM32, s, jv.ServoConfig(steps=3)))(sc).jaxpr
    step = _count(_scan_body(servo))
    assert step["dot_general"] == 0 and step["sin"] == 0
    assert step["div"] == 333, step
    ik = _count(jax.make_jaxpr(lambda T: jv.ik(R32, T))(jv.fk(R32, jnp.zeros(6, jnp.float32))).jaxpr)
    assert ik["div"] == 106, ik


def test_keeper_is_exact_and_passes_structural_zeros():
    keep = _xla.keeper(jnp.float32(3.7))
    x = jnp.asarray([1.5, -2.25, 1e-30], jnp.float32)
    np.testing.assert_array_equal(np.asarray(keep(x)), np.asarray(x))
    assert keep(None) is None
    assert _xla.fold_mul(x, 0.0) is None and _xla.fold_mul(x, 1.0) is x
    assert _xla.fold_add(None, None) is None and _xla.madd(None, None, x) is None


def test_wrap_angle_is_half_open():
    x = jnp.asarray([np.pi, -np.pi, 3 * np.pi, 0.0, 7.0])
    w = np.asarray(_xla.wrap_angle(x))
    assert (w > -np.pi).all() and (w <= np.pi + 1e-15).all()
    np.testing.assert_allclose(np.cos(w), np.cos(np.asarray(x)), atol=1e-12)


# --------------------------------------------------------------------------- rule 10: materialize


def test_materialize_is_exact_whatever_its_first_element():
    x = np.float32([[1.5, -2.25, np.inf], [np.nan, 3e-38, -0.0]])
    for first in (1.5, np.inf, -np.inf, np.nan, 0.0):
        y = x.copy()
        y[0, 0] = first
        out = np.asarray(jax.jit(_xla.materialize)(jnp.asarray(y)))
        np.testing.assert_array_equal(out, y)  # nan where nan, signs and infinities kept
        assert np.signbit(out[1, 2])


@pytest.mark.slow
def test_materialize_keeps_a_min_reduction_bitwise():
    robot, cam = R32, CAM32
    sc = jv.scenarios.random(robot, cam, 1, seed=5)
    view = jv.vision.visibility.prepare_view(robot, sc.T_ee_cam[0], sc.T_base_obj(robot)[0], sc.points_obj[0])
    q = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (4096, 6)), jnp.float32)
    m = lambda q: jv.vision.visibility.min_margin_at(robot, cam, view, q, 10.0)
    plain = jax.jit(lambda Q: jnp.min(jax.vmap(m)(Q).reshape(-1, 16), axis=1))(q)
    kept = jax.jit(lambda Q: jnp.min(_xla.materialize(jax.vmap(m)(Q)).reshape(-1, 16), axis=1))(q)
    np.testing.assert_array_equal(np.asarray(plain), np.asarray(kept))
