"""Interval evaluation of any JAX function: an interpreter of its jaxpr on intervals [lo, hi].

``interval_eval(fn, *args)`` traces ``fn`` (a pure function written in ``jax.numpy``, such as
:func:`~trustuav.engine._dynamics.closed_loop` of any registered model structure, or a
Jacobian or gradient of it taken by ``jax.jacfwd`` / ``jax.grad``) and evaluates its jaxpr
with each :class:`Interval` argument standing for every value between its ``lo`` and ``hi``.
Every output is an :class:`Interval` that contains the function's value at every point of the
argument box (an *enclosure*), or a plain array where the output does not depend on an
interval. The interpreter is itself written in ``jax.numpy``, so ``jax.jit`` and ``jax.vmap``
apply: one compiled program evaluates a batch of boxes.

The rules, one per primitive (:data:`RULES`):

- order-preserving primitives (``add``, ``exp``, ``sqrt``, ``logistic``, ``max``, sums,
  slicing, reshaping, stacking, padding, ...) map ``lo`` to ``lo`` and ``hi`` to ``hi``;
- ``sub``, ``neg``, ``rsqrt`` swap the ends where they reverse the order;
- ``mul`` takes the hull of the four products; ``div`` multiplies by the reciprocal and gives
  ``[-inf, inf]`` when the divisor's interval holds 0; ``integer_pow``, ``abs``, ``sin``,
  ``cos`` know where their extrema are; ``pow`` (for a positive base) is monotone in each
  argument, so its corners bound it;
- ``dot_general`` in midpoint-radius form (exact when one side is a point matrix);
- comparisons give boolean intervals (``lo``: certainly true, ``hi``: possibly true) and
  ``select_n`` takes the hull of the cases the selector may pick;
- ``jit``, ``custom_jvp_call``, ``custom_vjp_call`` and ``remat`` are evaluated inside;
  ``scan`` is unrolled; ``cond`` evaluates every branch and selects.

A primitive without a rule raises :class:`NotImplementedError` naming it.

**Rounding is not outward.** Every end point is computed in float64 with round-to-nearest,
as the model itself is, so an enclosure may miss the exact real-number range by a few units in
the last place. A result proven with a margin far above 1e-12 of the quantities involved is
unaffected; a rigorous (machine-checked) bound would need outward rounding, which XLA does
not offer.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ._config import jax_module

jax = jax_module()
import jax.extend.core as jex  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

__all__ = ["RULES", "Interval", "interval_eval", "interval_jaxpr", "point", "width"]


class Interval(NamedTuple):
    """Every value between ``lo`` and ``hi`` (arrays of one shape), elementwise."""

    lo: object
    hi: object

    @property
    def mid(self):
        return 0.5 * (self.lo + self.hi)

    @property
    def rad(self):
        return 0.5 * (self.hi - self.lo)

    @property
    def mag(self):
        """The largest magnitude, ``max(|lo|, |hi|)``: ``|v| ≤ mag`` for every v of the interval."""
        return jnp.maximum(jnp.abs(self.lo), jnp.abs(self.hi))


def point(x) -> Interval:
    """The degenerate interval ``[x, x]``."""
    x = jnp.asarray(x)
    return Interval(x, x)


def width(iv: Interval):
    return iv.hi - iv.lo


def _is_iv(v) -> bool:
    return isinstance(v, Interval)


def _iv(v) -> Interval:
    return v if _is_iv(v) else point(v)


def _nan_guard(lo, hi):
    """Both ends NaN where either is (an unknown stays unknown through the branching rules)."""
    bad = jnp.isnan(lo) | jnp.isnan(hi)
    return Interval(jnp.where(bad, jnp.nan, lo), jnp.where(bad, jnp.nan, hi))


# --------------------------------------------------------------------------- rules
def _increasing(prim):
    """A primitive increasing in every argument (or order-preserving, like a slice)."""

    def rule(*args, **params):
        los = [a.lo if _is_iv(a) else a for a in args]
        his = [a.hi if _is_iv(a) else a for a in args]
        lo, hi = prim.bind(*los, **params), prim.bind(*his, **params)
        if prim.multiple_results:
            return [Interval(a, b) for a, b in zip(lo, hi)]
        return Interval(lo, hi)

    return rule


def _decreasing(prim):
    def rule(x, **params):
        return Interval(prim.bind(x.hi, **params), prim.bind(x.lo, **params))

    return rule


def _sub(a, b, **_):
    a, b = _iv(a), _iv(b)
    return Interval(a.lo - b.hi, a.hi - b.lo)


def _neg(a, **_):
    return Interval(-a.hi, -a.lo)


def _mul(a, b, **_):
    if not _is_iv(b):  # a point factor: two products
        p, q = a.lo * b, a.hi * b
        return Interval(jnp.minimum(p, q), jnp.maximum(p, q))
    if not _is_iv(a):
        p, q = a * b.lo, a * b.hi
        return Interval(jnp.minimum(p, q), jnp.maximum(p, q))
    c = (a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi)
    lo = jnp.minimum(jnp.minimum(c[0], c[1]), jnp.minimum(c[2], c[3]))
    hi = jnp.maximum(jnp.maximum(c[0], c[1]), jnp.maximum(c[2], c[3]))
    return Interval(lo, hi)


def _reciprocal(b: Interval) -> Interval:
    zero = (b.lo <= 0) & (b.hi >= 0)
    lo = jnp.where(zero, -jnp.inf, 1.0 / b.hi)
    hi = jnp.where(zero, jnp.inf, 1.0 / b.lo)
    return _nan_guard(lo, hi)


def _div(a, b, **_):
    if not _is_iv(b):
        return _mul(a, 1.0 / b)
    return _mul(a, _reciprocal(b))


def _integer_pow(x, *, y, **_):
    if y == 0:
        return point(jnp.ones_like(x.lo))
    if y < 0:
        return _reciprocal(_integer_pow(x, y=-y))
    plo, phi = x.lo**y, x.hi**y
    if y % 2:  # odd: increasing
        return Interval(plo, phi)
    zero = (x.lo <= 0) & (x.hi >= 0)
    lo = jnp.where(zero, 0.0, jnp.minimum(plo, phi))
    return _nan_guard(lo, jnp.maximum(plo, phi))


def _square(x, **_):
    return _integer_pow(x, y=2)


def _abs(x, **_):
    lo = jnp.where(x.lo >= 0, x.lo, jnp.where(x.hi <= 0, -x.hi, 0.0))
    hi = x.mag
    return _nan_guard(lo, hi)


def _pow(x, y, **_):
    # x^y = exp(y log x) for x > 0 is monotone in x (sign of y) and in y (sign of log x): its
    # extremes over a box are at corners. A base interval reaching 0 or below is unknown
    # (NaN), unless the exponent is a point >= 1 and the base is >= 0.
    x, y = _iv(x), _iv(y)
    c = (x.lo**y.lo, x.lo**y.hi, x.hi**y.lo, x.hi**y.hi)
    lo = jnp.minimum(jnp.minimum(c[0], c[1]), jnp.minimum(c[2], c[3]))
    hi = jnp.maximum(jnp.maximum(c[0], c[1]), jnp.maximum(c[2], c[3]))
    ok = x.lo > 0
    lo = jnp.where(ok, lo, jnp.nan)
    return _nan_guard(lo, jnp.where(ok, hi, jnp.nan))


_TWO_PI = 2.0 * math.pi


def _has(lo, hi, at):
    """Whether [lo, hi] holds a point ``at + 2πk`` for an integer k."""
    return jnp.floor((hi - at) / _TWO_PI) >= jnp.ceil((lo - at) / _TWO_PI)


def _sin(x, **_):
    a, b = jnp.sin(x.lo), jnp.sin(x.hi)
    whole = (x.hi - x.lo) >= _TWO_PI
    hi = jnp.where(whole | _has(x.lo, x.hi, 0.5 * math.pi), 1.0, jnp.maximum(a, b))
    lo = jnp.where(whole | _has(x.lo, x.hi, -0.5 * math.pi), -1.0, jnp.minimum(a, b))
    return _nan_guard(lo, hi)


def _cos(x, **_):
    a, b = jnp.cos(x.lo), jnp.cos(x.hi)
    whole = (x.hi - x.lo) >= _TWO_PI
    hi = jnp.where(whole | _has(x.lo, x.hi, 0.0), 1.0, jnp.maximum(a, b))
    lo = jnp.where(whole | _has(x.lo, x.hi, math.pi), -1.0, jnp.minimum(a, b))
    return _nan_guard(lo, hi)


def _dot_general(a, b, **params):
    dot = lambda u, v: lax.dot_general(u, v, **params)  # noqa: E731
    if not _is_iv(b):
        c, r = dot(a.mid, b), dot(a.rad, jnp.abs(b))
    elif not _is_iv(a):
        c, r = dot(a, b.mid), dot(jnp.abs(a), b.rad)
    else:  # Rump's midpoint-radius product
        r = dot(jnp.abs(a.mid), b.rad) + dot(a.rad, jnp.abs(b.mid)) + dot(a.rad, b.rad)
        c = dot(a.mid, b.mid)
    return Interval(c - r, c + r)


# comparisons: boolean intervals, lo = certainly true, hi = possibly true
def _lt(a, b, **_):
    a, b = _iv(a), _iv(b)
    return Interval(a.hi < b.lo, a.lo < b.hi)


def _le(a, b, **_):
    a, b = _iv(a), _iv(b)
    return Interval(a.hi <= b.lo, a.lo <= b.hi)


def _gt(a, b, **_):
    return _lt(b, a)


def _ge(a, b, **_):
    return _le(b, a)


def _eq(a, b, **_):
    a, b = _iv(a), _iv(b)
    sure = (a.lo == a.hi) & (b.lo == b.hi) & (a.lo == b.lo)
    return Interval(sure, (a.lo <= b.hi) & (b.lo <= a.hi))


def _ne(a, b, **_):
    e = _eq(a, b)
    return Interval(~e.hi, ~e.lo)


def _not(a, **_):
    if a.lo.dtype == bool:
        return Interval(~a.hi, ~a.lo)
    return Interval(lax.bitwise_not(a.hi), lax.bitwise_not(a.lo))


def _select_n(which, *cases, **_):
    if not _is_iv(which):
        los = [c.lo if _is_iv(c) else c for c in cases]
        his = [c.hi if _is_iv(c) else c for c in cases]
        return Interval(lax.select_n(which, *los), lax.select_n(which, *his))
    k_lo, k_hi = which.lo.astype(jnp.int32), which.hi.astype(jnp.int32)
    lo = hi = None
    for k, c in enumerate(cases):
        c = _iv(c)
        may = (k_lo <= k) & (k <= k_hi)
        clo = jnp.where(may, c.lo, jnp.inf)
        chi = jnp.where(may, c.hi, -jnp.inf)
        lo = clo if lo is None else jnp.minimum(lo, clo)
        hi = chi if hi is None else jnp.maximum(hi, chi)
    return Interval(lo, hi)


def _convert(x, *, new_dtype, **params):
    if jnp.dtype(new_dtype) == jnp.bool_ and x.lo.dtype != jnp.bool_:  # x != 0
        return _ne(x, jnp.zeros((), x.lo.dtype))
    conv = lambda v: lax.convert_element_type(v, new_dtype)  # noqa: E731
    return Interval(conv(x.lo), conv(x.hi))


def _clamp(lo_b, x, hi_b, **_):
    lo_b, x, hi_b = _iv(lo_b), _iv(x), _iv(hi_b)
    return Interval(lax.clamp(lo_b.lo, x.lo, hi_b.lo), lax.clamp(lo_b.hi, x.hi, hi_b.hi))


def _sign(x, **_):
    return Interval(jnp.sign(x.lo), jnp.sign(x.hi))


def _pad(x, value, **params):
    x, value = _iv(x), _iv(value)
    return Interval(lax.pad(x.lo, value.lo, **params), lax.pad(x.hi, value.hi, **params))


def _reduce_prod(x, *, axes, **_):
    out = None
    for i in range(x.lo.shape[axes[0]]) if len(axes) == 1 else ():
        t = Interval(jnp.take(x.lo, i, axis=axes[0]), jnp.take(x.hi, i, axis=axes[0]))
        out = t if out is None else _mul(out, t)
    if out is None:
        raise NotImplementedError("interval rule for reduce_prod over several axes")
    return out


def _sub_jaxpr(closed, args):
    return interval_jaxpr(closed, *args)


def _call(*args, jaxpr=None, call_jaxpr=None, fun_jaxpr=None, **_):
    closed = jaxpr if jaxpr is not None else (call_jaxpr if call_jaxpr is not None else fun_jaxpr)
    if not hasattr(closed, "consts"):  # an open Jaxpr (remat)
        closed = jex.ClosedJaxpr(closed, ())
    return _sub_jaxpr(closed, args)


def _index(v, i):
    return Interval(v.lo[i], v.hi[i]) if _is_iv(v) else v[i]


def _stack_rows(rows):
    if any(_is_iv(r) for r in rows):
        rows = [_iv(r) for r in rows]
        return Interval(jnp.stack([r.lo for r in rows]), jnp.stack([r.hi for r in rows]))
    return jnp.stack(rows)


def _scan(*args, jaxpr, length, reverse, num_consts, num_carry, **_):
    consts, carry, xs = (
        list(args[:num_consts]),
        list(args[num_consts : num_consts + num_carry]),
        args[num_consts + num_carry :],
    )
    ys_steps = []
    order = range(length - 1, -1, -1) if reverse else range(length)
    for i in order:
        out = interval_jaxpr(jaxpr, *consts, *carry, *[_index(x, i) for x in xs])
        carry, ys = list(out[:num_carry]), out[num_carry:]
        ys_steps.append(ys)
    if reverse:
        ys_steps = ys_steps[::-1]
    n_ys = len(jaxpr.out_avals) - num_carry
    ys = [_stack_rows([s[k] for s in ys_steps]) for k in range(n_ys)]
    return [*carry, *ys]


def _cond(index, *args, branches, **_):
    outs = [interval_jaxpr(br, *args) for br in branches]
    return [_select_n(index, *[o[k] for o in outs]) for k in range(len(outs[0]))]


INCREASING = frozenset(
    (
        "add",
        "add_any",
        "max",
        "min",
        "exp",
        "exp2",
        "log",
        "log1p",
        "expm1",
        "sqrt",
        "cbrt",
        "tanh",
        "logistic",
        "atan",
        "asinh",
        "erf",
        "floor",
        "ceil",
        "round",
        "reduce_sum",
        "reduce_max",
        "reduce_min",
        "cumsum",
        "cummax",
        "cummin",
        "and",
        "or",
        "slice",
        "squeeze",
        "reshape",
        "broadcast_in_dim",
        "expand_dims",
        "concatenate",
        "stack",
        "unstack",
        "split",
        "transpose",
        "rev",
        "copy",
        "copy_p",
        "dynamic_slice",
        "gather",
        "real",
        "reduce_precision",
        "optimization_barrier",
    )
)
"""Primitives increasing in every argument, or order-preserving (selecting, moving or stacking
elements): ``lo`` maps to ``lo`` and ``hi`` to ``hi``."""

DECREASING = frozenset(("rsqrt",))
"""Primitives of one argument that reverse the order."""


def _build_rules() -> dict:
    return dict(
        sub=_sub,
        neg=_neg,
        mul=_mul,
        div=_div,
        integer_pow=_integer_pow,
        square=_square,
        abs=_abs,
        pow=_pow,
        sin=_sin,
        cos=_cos,
        dot_general=_dot_general,
        lt=_lt,
        le=_le,
        gt=_gt,
        ge=_ge,
        eq=_eq,
        ne=_ne,
        select_n=_select_n,
        convert_element_type=_convert,
        clamp=_clamp,
        sign=_sign,
        pad=_pad,
        reduce_prod=_reduce_prod,
        jit=_call,
        pjit=_call,
        closed_call=_call,
        custom_jvp_call=_call,
        custom_vjp_call=_call,
        custom_vjp_call_jaxpr=_call,
        remat=_call,
        checkpoint=_call,
        scan=_scan,
        cond=_cond,
        **{"not": _not},
    )


RULES = _build_rules()
"""Primitive name → interval rule ``rule(*args, **params)``; each argument an :class:`Interval`
or a plain array (besides :data:`INCREASING` and :data:`DECREASING`)."""


def _rule(prim):
    name = prim.name
    if name in RULES:
        return RULES[name]
    if name in INCREASING:
        return _increasing(prim)
    if name in DECREASING:
        return _decreasing(prim)
    raise NotImplementedError(
        f"no interval rule for the primitive {name!r}: trustuav.engine._interval lists the primitives "
        "it evaluates on intervals (RULES, INCREASING, DECREASING)"
    )


# --------------------------------------------------------------------------- interpreter
def interval_jaxpr(closed, *args):
    """Evaluate the closed jaxpr ``closed`` with ``args`` (each an :class:`Interval` or an
    array); returns the list of outputs (an :class:`Interval` wherever one depends on an
    interval argument, else a plain array)."""
    jaxpr = closed.jaxpr
    env: dict = {}

    def read(v):
        if type(v).__name__ == "Literal":
            return v.val
        return env[v]

    for v, c in zip(jaxpr.constvars, closed.consts):
        env[v] = c
    if len(args) != len(jaxpr.invars):
        raise TypeError(f"the jaxpr takes {len(jaxpr.invars)} arguments, got {len(args)}")
    for v, a in zip(jaxpr.invars, args):
        env[v] = a
    for eqn in jaxpr.eqns:
        ins = [read(v) for v in eqn.invars]
        prim = eqn.primitive
        if any(_is_iv(a) for a in ins):
            outs = _rule(prim)(*ins, **eqn.params)
        else:
            outs = prim.bind(*ins, **eqn.params)
        if not prim.multiple_results:
            outs = [outs]
        for v, o in zip(eqn.outvars, outs):
            if type(v).__name__ != "DropVar":
                env[v] = o
    return [read(v) for v in jaxpr.outvars]


def _shape_of(a):
    return jax.ShapeDtypeStruct(jnp.shape(a), jnp.result_type(a))


def interval_eval(fn, *args):
    """``fn(*args)`` on intervals: each leaf of ``args`` (pytrees allowed) an :class:`Interval`
    or an array. Returns ``fn``'s output pytree with an :class:`Interval` at each leaf that
    depends on an interval (an enclosure of that leaf's values over the argument box), a plain
    array elsewhere. Works under ``jax.jit`` and ``jax.vmap``."""
    leaves, tree = jax.tree.flatten(args, is_leaf=_is_iv)
    specs = [_shape_of(a.lo) if _is_iv(a) else _shape_of(a) for a in leaves]
    closed, out_tree = jax.make_jaxpr(lambda *ls: fn(*jax.tree.unflatten(tree, ls)), return_shape=True)(
        *specs
    )
    outs = interval_jaxpr(closed, *leaves)
    out_tree = jax.tree.structure(out_tree)
    return jax.tree.unflatten(out_tree, outs)
