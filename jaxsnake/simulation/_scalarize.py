"""`scalarize(f)`: a function of small arrays rewritten as a program on their entries.

Why: a right-hand side built by autodiff (Hessians of L, the saddle-point solve) is a
graph of 7-vectors and 7 × 7 matrices: slices, pads, broadcasts and small contractions,
most of whose arithmetic is on entries that are identically zero. XLA folds none of it
(0·x is not 0 for a float x that may be inf or NaN). On the thesis problem (2.25) the
array right-hand side costs 0.34–0.39 µs an evaluation inside an XLA:CPU loop kernel
(`jaxsnake._xla`), its scalar program 0.10–0.12 µs, the same as the closed form typed by
hand in `jnp` (0.11 µs; one core, 2026-12-18). Its cost is paid per evaluation, so use it
with a solver that evaluates the right-hand side in a loop (diffrax's own Runge–Kutta
methods and `LoopedRungeKutta` run their stages in one): unrolled 13 times into one kernel
(`UnrolledRungeKutta`), the scalar program ran at ~0.3 µs an evaluation.

Sines and cosines are most of what is left (XLA:CPU calls libm for float64): each angle's
are computed once, and those of a sum a ± b by the addition theorems from those of a and b
where that leaves fewer angles (`_Trigonometry`): the thesis board's θ + φ, θ − φ and φ
become θ and φ.

`scalarize` traces f to a jaxpr once and evaluates that jaxpr with every array replaced
by the NumPy object array of its entries: each entry is either a Python number (an
entry known at trace time, such as the structural zeros of a mass matrix) or a JAX
scalar. Data movement (slices, pads, reshapes, concatenations, constant-index gathers
and scatters) becomes bookkeeping at trace time; arithmetic on known entries is done at
trace time (0·x = 0, 0 + x = x, 1·x = x, …); what is left is a graph of scalar
operations. Under `vmap` each is one elementwise operation over the lanes, which XLA
fuses into a few kernels. The result equals f's to round-off (the order of summation
of a contraction may differ; NaN from 0·inf in a folded product is not produced).

Supported: elementwise primitives, the data-movement primitives above, `dot_general`,
sum/max/min/argmax/argmin reductions, `select_n`, `iota` and nested `jit` and
`custom_jvp`/`custom_vjp` calls. Control flow (`cond`, `while`, `scan`) and
data-dependent indices raise `NotImplementedError` at trace time.
"""

import contextvars
import functools
import itertools
import operator

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.extend import core as jcore

_Known = (int, float, bool, np.number, np.bool_)

_ELEMENTWISE = {
    "abs", "acos", "acosh", "add", "add_any", "and", "asin", "asinh", "atan", "atan2", "atanh",
    "cbrt", "ceil", "clamp", "copy", "copy_p", "cos", "cosh", "div", "eq", "erf", "erf_inv", "exp",
    "exp2", "expm1", "floor", "ge", "gt", "integer_pow", "is_finite", "le", "log", "log1p",
    "logistic", "lt", "max", "min", "mul", "ne", "neg", "nextafter", "not", "or", "pow", "rem",
    "round", "rsqrt", "select_n", "sign", "sin", "sinh", "sqrt", "square", "sub", "tan", "tanh",
    "xor", "convert_element_type", "reduce_precision", "real", "imag", "stop_gradient",
}  # fmt: skip

# Primitives that only move entries (their float operands enter linearly, at fixed places)
# and are not handled one by one below: their index map is found by evaluating them.
_MOVEMENT = {"gather", "scatter-add", "scatter", "dynamic_slice", "dynamic_update_slice"}


def _known(x) -> bool:
    return isinstance(x, _Known)


def _is(x, value) -> bool:
    return _known(x) and x == value and not isinstance(x, (bool, np.bool_))


def _fold(prim, args, params, in_dtypes, dtype):
    """The result of one scalar operation when it is known at trace time, else None."""
    name = prim.name
    if all(_known(a) for a in args):
        values = [np.asarray(a, dt) for a, dt in zip(args, in_dtypes, strict=True)]
        if name in _NUMPY:
            out = _NUMPY[name](*values, **{k: params[k] for k in ("new_dtype", "y") if k in params})
        else:
            with jax.ensure_compile_time_eval():
                out = prim.bind(*values, **params)
        return np.asarray(out).astype(dtype).item()
    if name in ("mul",):
        a, b = args
        if _is(a, 0) or _is(b, 0):
            return 0
        if _is(a, 1):
            return _Same(b)
        if _is(b, 1):
            return _Same(a)
    elif name in ("add", "add_any"):
        a, b = args
        if _is(a, 0):
            return _Same(b)
        if _is(b, 0):
            return _Same(a)
    elif name == "sub":
        a, b = args
        if _is(b, 0):
            return _Same(a)
    elif name == "div":
        a, b = args
        if _is(a, 0):
            return 0
        if _is(b, 1):
            return _Same(a)
    elif name == "select_n":
        if _known(args[0]):
            return _Same(args[1 + int(args[0])])
    elif name == "integer_pow" and params["y"] == 1:
        return _Same(args[0])
    return None


_NUMPY = {
    "add": lambda a, b: a + b,
    "add_any": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b if a.dtype.kind == "f" else np.trunc(a / b),
    "neg": lambda a: -a,
    "eq": lambda a, b: a == b,
    "ne": lambda a, b: a != b,
    "lt": lambda a, b: a < b,
    "le": lambda a, b: a <= b,
    "gt": lambda a, b: a > b,
    "ge": lambda a, b: a >= b,
    "and": lambda a, b: a & b,
    "or": lambda a, b: a | b,
    "not": lambda a: ~a,
    "max": np.maximum,
    "min": np.minimum,
    "abs": np.abs,
    "sign": np.sign,
    "select_n": lambda p, *cases: cases[int(p)],
    "convert_element_type": lambda a, new_dtype: a.astype(new_dtype),
    "integer_pow": lambda a, y: a**y,
}
"""NumPy forms of the operations most often met with known operands (else JAX, eagerly)."""


class _Same:
    """A folded result that is one of the operands (kept as it is)."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


@jax.custom_jvp
def _sincos(x):
    """(sin x, cos x) of a traced scalar, computed once however many operations read them.

    XLA:CPU calls libm for float64 sine and cosine, and its fusion pass copies an
    elementwise producer into every fusion that reads it: the thesis right-hand side's
    scalar program held 20 sines and 18 cosines of 3 angles after fusion, and libm took
    43% of the batch's time (`perf`, 2026-12-18). The values leave a while loop of one
    pass (none for a NaN, whose sine is NaN anyway), whose trip count XLA cannot know, so
    they are computed there once and read from its outputs; the derivative is the closed
    form (sin' = cos, cos' = −sin), so the loop is never differentiated. Elsewhere (a GPU,
    where a while loop waits on the host for its condition) plain `sin` and `cos`."""

    def once(x):
        def body(carry):
            i, _, _, x = carry
            return i + 1, jnp.sin(x), jnp.cos(x), x

        start = (x != x).astype(jnp.int32)
        _, sin, cos, _ = jax.lax.while_loop(lambda carry: carry[0] < 1, body, (start, x, x, x))
        return sin, cos

    return jax.lax.platform_dependent(x, cpu=once, default=lambda x: (jnp.sin(x), jnp.cos(x)))


@_sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin, cos = _sincos(x)
    return (sin, cos), (cos * dx, -sin * dx)


class _Trigonometry:
    """The sines and cosines of one `scalarize` evaluation.

    Each traced entry an operation makes gets a label, its operation's place in the
    evaluation (the same in every evaluation of one jaxpr: what is folded depends on the
    jaxpr alone). A first evaluation, thrown away, records which labels are the arguments
    of a sine or cosine and which are sums a ± b of two labelled entries (`plan`); the
    real one then takes sin(a ± b) = sin a cos b ± cos a sin b and cos(a ± b) = cos a cos b
    ∓ sin a sin b where that leaves fewer angles to compute (the thesis board needs θ + φ,
    θ − φ and φ; by the identities, θ and φ). Each angle's sine and cosine are computed
    once (`_sincos`), cached by the id of the argument (kept with them, so the id is not
    reused while the evaluation runs)."""

    def __init__(self, expand: frozenset | None = None):
        self.survey = expand is None  # the first evaluation: record only
        self.count = 0
        self.labels: dict[int, tuple] = {}  # id(entry) -> (label, entry)
        self.entries: dict = {}  # label -> entry
        self.sums: dict[int, tuple] = {}  # label -> (label of a, label of b, ±1)
        self.angles: set = set()  # labels of the arguments of sin and cos
        self.expand = expand or frozenset()  # labels of the sums to take by the identities
        self.values: dict[int, tuple] = {}  # id(x) -> (sin x, cos x, x)

    def label(self, x):
        entry = self.labels.get(id(x))
        return None if entry is None else entry[0]

    def name(self, x, label):
        self.labels[id(x)] = (label, x)
        self.entries[label] = x

    def sincos(self, x):
        label = self.label(x)
        if label is not None:
            self.angles.add(label)
        if self.survey:  # new, unlabelled stand-ins: the survey's values are not used
            return -x, -x
        if id(x) not in self.values:
            if label in self.expand:
                a, b, sign = self.sums[label]
                (sa, ca), (sb, cb) = self.sincos(self.entries[a]), self.sincos(self.entries[b])
                self.values[id(x)] = (sa * cb + sign * (ca * sb), ca * cb - sign * (sa * sb), x)
            else:
                self.values[id(x)] = (*_sincos(x), x)
        return self.values[id(x)][:2]

    def plan(self) -> frozenset:
        """The sums to expand: from all the sums among the angles and (recursively) among
        their terms, each dropped unless that would add an angle; those if they leave fewer
        angles than none, else none."""

        def needed(expand):
            out, todo = set(), list(self.angles)
            while todo:
                x = todo.pop()
                if x in expand:
                    todo.extend(self.sums[x][:2])
                else:
                    out.add(x)
            return len(out)

        expand, todo = set(), [x for x in self.angles if x in self.sums]
        while todo:  # the sums among the angles, and the sums among their terms
            x = todo.pop()
            if x not in expand:
                expand.add(x)
                todo.extend(y for y in self.sums[x][:2] if y in self.sums)
        for x in sorted(expand, key=str):
            if needed(expand - {x}) <= needed(expand):
                expand.discard(x)
        return frozenset(expand) if needed(expand) < needed(set()) else frozenset()


_TRIGONOMETRY: contextvars.ContextVar[_Trigonometry | None] = contextvars.ContextVar(
    "trigonometry", default=None
)


def _scalar_op(prim, args, params, in_dtypes, out_dtype):
    """One operation on entries (Python numbers or JAX scalars) of dtypes `in_dtypes`."""
    trig = _TRIGONOMETRY.get()
    if trig is not None:
        label = trig.count
        trig.count += 1
    folded = _fold(prim, args, params, in_dtypes, out_dtype)
    if isinstance(folded, _Same):
        return _as_dtype(folded.value, out_dtype)
    if folded is not None:
        return folded
    ops = [jnp.asarray(a, dt) if _known(a) else a for a, dt in zip(args, in_dtypes, strict=True)]
    if trig is None:
        return prim.bind(*ops, **params)
    if prim.name in ("sin", "cos") and not params.get("accuracy"):
        return trig.sincos(ops[0])[0 if prim.name == "sin" else 1]
    out = prim.bind(*ops, **params)
    trig.name(out, label)
    if prim.name in ("add", "add_any", "sub") and jnp.issubdtype(out_dtype, jnp.floating):
        a, b = (trig.label(x) for x in args)
        if a is not None and b is not None:
            trig.sums[label] = (a, b, -1 if prim.name == "sub" else 1)
    return out


def _entries(x) -> np.ndarray:
    """The object array of the entries of an array (a tracer's entries are its scalars)."""
    shape = np.shape(x)
    if isinstance(x, (np.ndarray, np.generic) + _Known):
        arr = np.asarray(x)
        out = np.empty(shape, object)
        for idx in np.ndindex(shape):
            out[idx] = arr[idx].item()
        return out
    out = np.empty(shape, object)
    flat = jnp.ravel(x)
    for i, idx in enumerate(np.ndindex(shape)):
        out[idx] = flat[i]
    return out


def _scalar_entry(value) -> np.ndarray:
    """The 0-d object array holding `value` (NumPy indexing returns bare entries)."""
    out = np.empty((), object)
    out[()] = value
    return out


def _array(entries: np.ndarray, aval):
    """The JAX array of `aval`'s shape and dtype made of `entries`."""
    flat = [jnp.asarray(e, aval.dtype) for e in entries.reshape(-1)]
    if not flat:
        return jnp.zeros(aval.shape, aval.dtype)
    return jnp.stack(flat).reshape(aval.shape)


def _elementwise(prim, args, params, in_dtypes, outaval):
    shape = outaval.shape
    out = np.empty(shape, object)
    args = [np.broadcast_to(a, shape) if a.shape != shape else a for a in args]
    for idx in np.ndindex(shape):
        out[idx] = _scalar_op(prim, [a[idx] for a in args], params, in_dtypes, outaval.dtype)
    return out


def _sum(terms):
    terms = [t for t in terms if not _is(t, 0)]
    if not terms:
        return 0
    known = [t for t in terms if _known(t)]
    traced = [t for t in terms if not _known(t)]
    total = functools.reduce(operator.add, traced) if traced else None
    if known:
        k = sum(known)
        if total is None:
            return k
        if k != 0:
            total = total + k
    return total


def _mul(a, b):
    if _is(a, 0) or _is(b, 0):
        return 0
    if _is(a, 1):
        return b
    if _is(b, 1):
        return a
    return a * b


def _dot_general(lhs, rhs, params, outaval):
    (lc, rc), (lb, rb) = params["dimension_numbers"]
    lf = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
    rf = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
    L = np.transpose(lhs, list(lb) + lf + list(lc))
    R = np.transpose(rhs, list(rb) + rf + list(rc))
    nb = int(np.prod([lhs.shape[d] for d in lb], dtype=int))
    nl = int(np.prod([lhs.shape[d] for d in lf], dtype=int))
    nr = int(np.prod([rhs.shape[d] for d in rf], dtype=int))
    nc = int(np.prod([lhs.shape[d] for d in lc], dtype=int))
    L, R = L.reshape(nb, nl, nc), R.reshape(nb, nr, nc)
    out = np.empty((nb, nl, nr), object)
    for b, i, j in itertools.product(range(nb), range(nl), range(nr)):
        out[b, i, j] = _as_dtype(_sum([_mul(L[b, i, c], R[b, j, c]) for c in range(nc)]), outaval.dtype)
    return out.reshape(outaval.shape)


def _as_dtype(x, dtype):
    if _known(x):
        return np.asarray(x).astype(dtype).item()
    return x if x.dtype == dtype else x.astype(dtype)


def _reduce(values, name, dtype):
    values = list(values)
    if name == "reduce_sum":
        return _as_dtype(_sum(values), dtype)
    if name == "reduce_prod":
        return _as_dtype(functools.reduce(_mul, values, 1), dtype)
    op = {"reduce_max": "max", "reduce_min": "min", "reduce_and": "and", "reduce_or": "or"}[name]
    acc = values[0]
    for v in values[1:]:
        acc = _scalar_op(_PRIM_BY_NAME[op], [acc, v], {}, [dtype, dtype], dtype)
    return acc


def _arg_reduce(values, name, dtype, index_dtype):
    """argmax/argmin: the first index of the largest/smallest entry (NaN-free operands)."""
    better, select = _PRIM_BY_NAME["gt" if name == "argmax" else "lt"], _PRIM_BY_NAME["select_n"]
    best, where = values[0], 0
    for j, v in enumerate(values[1:], 1):
        take = _scalar_op(better, [v, best], {}, [dtype, dtype], np.bool_)
        best = _scalar_op(select, [take, best, v], {}, [np.bool_, dtype, dtype], dtype)
        where = _scalar_op(select, [take, where, j], {}, [np.bool_, index_dtype, index_dtype], index_dtype)
    return _as_dtype(where, index_dtype)


_PRIM_BY_NAME = {p.name: p for p in (jax.lax.max_p, jax.lax.min_p, jax.lax.and_p, jax.lax.or_p,
                                     jax.lax.gt_p, jax.lax.lt_p, jax.lax.select_n_p)}  # fmt: skip


def _movement(eqn, ins):
    """A primitive that only moves entries (gather, scatter, dynamic slices) with indices
    known at trace time, by evaluations on labels: each entry of a float operand gets a
    distinct number and one evaluation says where each output entry comes from (0: a
    filled entry). A scatter-add is its operand plus the scatter-add of its updates into
    zeros, where several updates may meet: there the labels are distinct powers of two,
    52 at a time, so that every sum decodes exactly."""
    name = eqn.primitive.name
    floats = [i for i, v in enumerate(eqn.invars) if jnp.issubdtype(v.aval.dtype, jnp.inexact)]
    args = []
    for i, v in enumerate(eqn.invars):
        if i in floats:
            args.append(np.zeros(v.aval.shape, v.aval.dtype))  # labels, below
            continue
        if not all(_known(e) for e in ins[i].reshape(-1)):
            raise NotImplementedError(f"scalarize: {name} with indices known only at run time")
        args.append(np.array(list(ins[i].reshape(-1)), v.aval.dtype).reshape(v.aval.shape))

    def evaluate():
        with jax.ensure_compile_time_eval():
            return np.asarray(eqn.primitive.bind(*args, **eqn.params))

    outaval = eqn.outvars[0].aval
    terms = np.empty(outaval.shape, object)
    for idx in np.ndindex(outaval.shape):
        terms[idx] = [ins[0][idx]] if name == "scatter-add" else []
    if name == "scatter-add":
        u = floats[-1]  # the updates
        sources = list(np.ndindex(ins[u].shape))
        for start in range(0, len(sources), 52):
            chunk = sources[start : start + 52]
            args[u] = np.zeros(ins[u].shape, eqn.invars[u].aval.dtype)
            for k, src in enumerate(chunk):
                args[u][src] = 2.0**k
            labels = evaluate()
            for idx in np.ndindex(outaval.shape):
                bits = int(labels[idx])
                terms[idx] += [ins[u][src] for k, src in enumerate(chunk) if bits >> k & 1]
    else:
        sources = [None]
        for i in floats:
            labels = len(sources) + np.arange(ins[i].size, dtype=np.float64)
            sources.extend((i, src) for src in np.ndindex(ins[i].shape))
            args[i] = labels.reshape(ins[i].shape).astype(eqn.invars[i].aval.dtype)
        labels = evaluate()
        for idx in np.ndindex(outaval.shape):
            source = sources[int(labels[idx])]
            terms[idx] = [0 if source is None else ins[source[0]][source[1]]]
    out = np.empty(outaval.shape, object)
    for idx in np.ndindex(outaval.shape):
        out[idx] = _as_dtype(_sum(terms[idx]), outaval.dtype)
    return [out]


def _eval_jaxpr(jaxpr, consts, args):
    env = {}

    def read(v):
        if isinstance(v, jcore.Literal):
            return _entries(np.asarray(v.val, v.aval.dtype))
        return env[v]

    for v, c in zip(jaxpr.constvars, consts, strict=True):
        env[v] = _entries(c)
    for v, a in zip(jaxpr.invars, args, strict=True):
        env[v] = a
    for eqn in jaxpr.eqns:
        ins = [read(v) for v in eqn.invars]
        outs = _eval_eqn(eqn, ins)
        for v, o in zip(eqn.outvars, outs, strict=True):
            env[v] = o if isinstance(o, np.ndarray) else _scalar_entry(o)
    return [read(v) for v in jaxpr.outvars]


def _closed(j):
    return (j.jaxpr, j.consts) if hasattr(j, "consts") else (j, ())


def _eval_eqn(eqn, ins):
    name, p = eqn.primitive.name, eqn.params
    outaval = eqn.outvars[0].aval
    if name in _ELEMENTWISE:
        return [_elementwise(eqn.primitive, ins, p, [v.aval.dtype for v in eqn.invars], outaval)]
    if name in ("jit", "pjit", "closed_call", "core_call", "remat", "checkpoint"):
        return _eval_jaxpr(*_closed(p.get("jaxpr", p.get("call_jaxpr"))), ins)
    if name == "custom_jvp_call":
        return _eval_jaxpr(*_closed(p["call_jaxpr"]), ins)
    if name == "custom_vjp_call":
        return _eval_jaxpr(*_closed(p.get("call_jaxpr", p.get("fun_jaxpr"))), ins)
    x = ins[0] if ins else None
    if name == "broadcast_in_dim":
        shape, dims = p["shape"], p["broadcast_dimensions"]
        expanded = x.reshape([x.shape[dims.index(d)] if d in dims else 1 for d in range(len(shape))])
        return [np.broadcast_to(expanded, shape).copy()]
    if name == "reshape":
        return [x.reshape(p["new_sizes"])]
    if name == "squeeze":
        return [np.squeeze(x, axis=tuple(p["dimensions"]))]
    if name == "expand_dims":
        return [np.expand_dims(x, p["dimensions"])]
    if name == "transpose":
        return [np.transpose(x, p["permutation"])]
    if name == "rev":
        return [np.flip(x, axis=tuple(p["dimensions"]))]
    if name == "slice":
        strides = p["strides"] or (1,) * x.ndim
        bounds = zip(p["start_indices"], p["limit_indices"], strides, strict=True)
        return [x[tuple(slice(*b) for b in bounds)]]
    if name == "concatenate":
        return [np.concatenate(ins, axis=p["dimension"])]
    if name == "stack":
        return [np.stack(ins, axis=p["axis"])]
    if name == "unstack":
        return [np.take(x, i, axis=p["axis"]) for i in range(x.shape[p["axis"]])]
    if name == "split":
        bounds = np.cumsum(p["sizes"])[:-1]
        return list(np.split(x, bounds, axis=p["axis"]))
    if name == "pad":
        fill = ins[1].reshape(()).item() if ins[1].ndim == 0 else ins[1].item()
        return [_pad(x, fill, p["padding_config"])]
    if name == "iota":
        shape, axis = p["shape"], p["dimension"]
        ramp = np.arange(shape[axis], dtype=p["dtype"])
        ramp = ramp.reshape([-1 if d == axis else 1 for d in range(len(shape))])
        return [_entries(np.broadcast_to(ramp, shape))]
    if name == "dot_general":
        return [_dot_general(ins[0], ins[1], p, outaval)]
    if name in ("reduce_sum", "reduce_prod", "reduce_max", "reduce_min", "reduce_and", "reduce_or"):
        axes = tuple(p["axes"])
        keep = [d for d in range(x.ndim) if d not in axes]
        moved = np.transpose(x, keep + list(axes)).reshape([x.shape[d] for d in keep] + [-1])
        out = np.empty(outaval.shape, object)
        for idx in np.ndindex(outaval.shape):
            out[idx] = _reduce(moved[idx], name, outaval.dtype)
        return [out]
    if name in ("argmax", "argmin"):
        (axis,) = p["axes"]
        moved = np.moveaxis(x, axis, -1)
        out = np.empty(outaval.shape, object)
        for idx in np.ndindex(outaval.shape):
            out[idx] = _arg_reduce(list(moved[idx]), name, eqn.invars[0].aval.dtype, p["index_dtype"])
        return [out]
    if name in _MOVEMENT:
        return _movement(eqn, ins)
    raise NotImplementedError(f"scalarize: no rule for the primitive {name!r}")


def _pad(x, fill, config):
    out = x
    for axis, (lo, hi, interior) in enumerate(config):
        parts = []
        n = out.shape[axis]
        filler = lambda k: np.full(out.shape[:axis] + (k,) + out.shape[axis + 1 :], fill, object)  # noqa: E731
        for i in range(n):
            parts.append(np.take(out, [i], axis=axis))
            if interior and i < n - 1:
                parts.append(filler(interior))
        body = np.concatenate(parts, axis=axis) if parts else filler(0)
        if lo < 0:
            body = np.take(body, range(-lo, body.shape[axis]), axis=axis)
        elif lo:
            body = np.concatenate([filler(lo), body], axis=axis)
        if hi < 0:
            body = np.take(body, range(0, body.shape[axis] + hi), axis=axis)
        elif hi:
            body = np.concatenate([body, filler(hi)], axis=axis)
        out = body
    return out


def _evaluate(closed, arrays, trig: _Trigonometry):
    """The closed jaxpr evaluated on the entries of `arrays`, with `trig` recording."""
    token = _TRIGONOMETRY.set(trig)
    try:
        inputs = [_entries(x) for x in arrays]
        for k, entries in enumerate(inputs):
            for idx in np.ndindex(entries.shape):
                if not _known(entries[idx]):
                    trig.name(entries[idx], ("input", k, idx))
        return _eval_jaxpr(closed.jaxpr, closed.consts, inputs)
    finally:
        _TRIGONOMETRY.reset(token)


def _has_trigonometry(jaxpr) -> bool:
    """Whether `jaxpr` (or one nested in it) takes a sine or cosine."""
    for eqn in jaxpr.eqns:
        if eqn.primitive.name in ("sin", "cos"):
            return True
        for sub in jcore.jaxprs_in_params(eqn.params):
            if _has_trigonometry(sub):
                return True
    return False


def scalarize(f):
    """f rewritten as scalar operations on the entries of its arrays (see the module
    docstring): the same values to round-off, a graph that XLA fuses under `vmap`.

    **Arguments:** `f(*args)`, a function of PyTrees of small arrays (its jaxpr is
    unrolled entry by entry, so the cost of tracing grows with the entries touched).

    **Returns:** `g(*args)` with f's signature and outputs. **Raises**
    `NotImplementedError` (when g is traced) if f uses control flow or indices that are
    known only at run time.
    """

    @functools.wraps(f)
    def g(*args):
        # arrays are the program's inputs; any other leaf is a constant of f
        dynamic, static = eqx.partition(args, eqx.is_array)
        flat, tree = jax.tree.flatten(dynamic)

        def on_arrays(*xs):
            return f(*eqx.combine(jax.tree.unflatten(tree, xs), static))

        closed, out_shape = jax.make_jaxpr(on_arrays, return_shape=True)(*flat)
        expand = frozenset()
        if _has_trigonometry(closed.jaxpr):
            survey = _Trigonometry()

            def record(*xs):  # traced only for what `survey` records; its outputs are unused
                _evaluate(closed, xs, survey)

            jax.make_jaxpr(record)(*flat)
            expand = survey.plan()
        outs = _evaluate(closed, flat, _Trigonometry(expand))
        leaves = [_array(o, v.aval) for o, v in zip(outs, closed.jaxpr.outvars, strict=True)]
        return jax.tree.unflatten(jax.tree.structure(out_shape), leaves)

    return g
