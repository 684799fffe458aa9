"""`simulate_batch`: many trajectories in one jit-compiled call, chunked and sharded.

The batch runs inside `jax.shard_map` over a one-axis device `Mesh` ("batch"): each
device sets up its slice of a chunk as `simulate` would (`vmap`), integrates it on its
own pool of lanes (`_pool.integrate_pool`, no cross-device synchronisation per step),
and assembles the trajectories; chunks run one after the other with a progress bar on
the host in between.

Several hosts: start one process per host (or per GPU), call
`jax.distributed.initialize(...)` before anything else touches JAX, and make the same
`simulate_batch` call with the same full batch in every process; `jax.devices()` is
then the global device list, each process feeds the shards its devices own
(`jax.make_array_from_callback`) and gets the whole result back
(`multihost_utils.process_allgather`). For example, two hosts:

    host0$ python run.py --coordinator host0:12345 --num-processes 2 --process-id 0
    host1$ python run.py --coordinator host0:12345 --num-processes 2 --process-id 1

with `jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)`
at the top of run.py (under SLURM, `srun -N 2 python run.py` and a bare
`jax.distributed.initialize()` find these values themselves).
"""

import math
from collections.abc import Iterable, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ._dynamics import model_dimension, shape_indices, singularity_indicators
from ._pool import integrate_pool
from ._simulate import (
    INITIAL_RESIDUAL_TOLERANCE,
    RANK_TOLERANCE,
    SINGULAR_TOLERANCE,
    SINGULARITY_ROOT_FINDER,
    _as_system,
    _assemble,
    _pad,
    _problem,
    singularity_condition,
)
from ._trajectory import Trajectory
from .inputs import PrescribedShape, signal_derivatives
from .systems import num_constraints, num_coordinates

BATCHABLE = ("system", "q0", "qdot0", "p0", "inputs")
"""The arguments of `simulate_batch` that can carry a batch axis."""

DEFAULT_CHUNK_SIZE = 1024
"""Trajectories per chunk when `chunk_size` is not given (rounded up to a multiple of
the number of devices)."""

DEFAULT_LANES = 32
"""Elements each device integrates at once (its pool's lanes, see `integrate_pool`)."""

_AXIS = "batch"
_NOT_ALLOWED = ("progress_meter", "system", "q0", "qdot0", "p0", "inputs")


def _float_array(x):
    return None if x is None else jnp.asarray(x, dtype=jnp.result_type(float))


def _batched_names(batch, args: dict) -> tuple[str, ...]:
    """Names of the batched arguments; `None` means the initial conditions given with
    two dimensions (B, N)."""
    if batch is None:
        names = tuple(n for n in ("q0", "qdot0", "p0") if args[n] is not None and args[n].ndim == 2)
    else:
        names = (batch,) if isinstance(batch, str) else tuple(batch)
        for n in names:
            if n not in BATCHABLE:
                raise ValueError(f"batch names arguments among {BATCHABLE}, got {n!r}")
            if args[n] is None:
                raise ValueError(f"{n} is listed in batch but not given")
    if not names:
        raise ValueError(
            "nothing is batched: give q0/qdot0/p0 of shape (B, N) or name the batched "
            f"arguments in batch= (among {BATCHABLE})"
        )
    return names


def _batch_size(args: dict, names: Sequence[str]) -> int:
    sizes = {}
    for n in names:
        leaves = [x for x in jax.tree.leaves(args[n]) if eqx.is_array(x)]
        if not leaves:
            raise ValueError(f"{n} is listed in batch but has no array leaves")
        for x in leaves:
            if x.ndim == 0:
                raise ValueError(f"every array of the batched argument {n} needs a leading batch axis")
            sizes.setdefault(x.shape[0], n)
    if len(sizes) != 1:
        raise ValueError(
            "batched arguments disagree on the batch size: "
            + ", ".join(f"{n}: {b}" for b, n in sizes.items())
        )
    (B,) = sizes
    if B == 0:
        raise ValueError("the batch is empty")
    return B


@eqx.filter_jit
def _initial_indicators(system, q0, qdot0, inputs, axes, model, t0):
    """(|rank indicator|, |matrix indicator|, relative constraint residual) of each
    element's initial state, as `simulate` computes them."""

    def indicators(system, q0, qdot0, inputs):
        N = model_dimension(system, model)
        n = num_coordinates(system)
        if q0.shape[-1] not in (N, n):
            return jnp.ones(3)  # the shape error is raised, with its message, by simulate
        q0 = _pad(q0, N)
        if qdot0 is not None and qdot0.shape[-1] not in (N, n):
            return jnp.ones(3)
        if isinstance(inputs, PrescribedShape):
            s, sdot, _ = signal_derivatives(inputs.signal, jnp.asarray(t0, q0.dtype))
            if s.shape != (len(system.inputs),):
                return jnp.ones(3)
            q0 = q0.at[shape_indices(system)].set(s)
            if qdot0 is not None:
                qdot0 = _pad(qdot0, N).at[shape_indices(system)].set(sdot)
        rank, matrix = singularity_indicators(system, q0)
        residual = jnp.zeros(())
        if model == "nonholonomic" and num_constraints(system) and qdot0 is not None:
            viol = jnp.max(jnp.abs(system.constraint_forms(q0[:n]) @ qdot0[:n]))
            residual = viol / (1.0 + jnp.max(jnp.abs(qdot0)))
        return jnp.stack([jnp.abs(rank), jnp.abs(matrix), residual])

    return eqx.filter_vmap(indicators, in_axes=axes)(system, q0, qdot0, inputs)


def _check_initial(args: dict, names, kwargs) -> None:
    """The checks `simulate` makes on concrete initial data, for every batch element
    (under `vmap` they cannot run inside `simulate`). Raises `ValueError` naming the
    first bad element."""
    for n in ("q0", "qdot0", "p0"):
        x = args[n]
        if x is not None and not np.all(np.isfinite(np.asarray(x))):
            where = np.argwhere(~np.isfinite(np.asarray(x)))[0]
            raise ValueError(
                f"{n} contains NaN or inf" + (f" (batch element {where[0]})" if n in names else "")
            )
    axes = tuple(0 if n in names else None for n in ("system", "q0", "qdot0", "inputs"))
    values = _initial_indicators(
        args["system"],
        args["q0"],
        args["qdot0"],
        args["inputs"],
        axes,
        kwargs.get("model", "extended"),
        float(kwargs.get("t0", 0.0)),
    )
    values = np.asarray(values)
    singular = "the initial configuration is singular: "
    for col, limit, what in (
        (0, RANK_TOLERANCE, "the constraint one-forms lose rank there"),
        (1, SINGULAR_TOLERANCE, "the system matrix (2.27) is singular there"),
    ):
        bad = np.flatnonzero(values[:, col] < limit)
        if bad.size:
            raise ValueError(f"{singular}{what} (batch element {bad[0]})")
    bad = np.flatnonzero(values[:, 2] > INITIAL_RESIDUAL_TOLERANCE)
    if bad.size:
        raise ValueError(
            f"qdot0 violates the constraints (batch element {bad[0]}); use "
            "jaxsnake.project_velocities to make it consistent"
        )


def _make_mesh(devices) -> Mesh:
    devices = jax.devices() if devices is None else list(devices)
    if not devices:
        raise ValueError("devices must not be empty")
    return Mesh(np.asarray(devices), (_AXIS,))


def _slice_pad(part, size: int):
    """`part` (host NumPy, at most `size` rows) padded to `size` rows by repeating its
    last row."""
    if part.shape[0] < size:
        part = np.concatenate([part, np.repeat(part[-1:], size - part.shape[0], axis=0)])
    return part


def _to_global(x, sharding: NamedSharding):
    """A global array from the host copy `x` that every process holds (works on one host
    and on several after `jax.distributed.initialize`)."""
    x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])


def _to_host(x):
    if x.is_fully_addressable:
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def _merge(batched: dict, shared: dict) -> dict:
    return {n: (batched[n] if n in batched else shared[n]) for n in BATCHABLE}


# The parts of `simulate`'s problem that differ from element to element.
_PER_ELEMENT = ("system", "inputs", "y0", "signs")


@eqx.filter_jit
def _run_chunk(batched: dict, counts, shared: dict, kwargs: dict, mesh: Mesh, lanes: int):
    """One chunk, inside `shard_map` so that each device runs its own slice: each
    element's problem as `simulate` sets it up (`vmap`), the slice integrated by a pool
    of `lanes` lanes (`integrate_pool`, the steps of `diffeqsolve`), and each element's
    `Trajectory` assembled as `simulate` does. Returns the batched `Trajectory` (its
    non-array parts are static outputs of the jit)."""
    b_arr, b_static = eqx.partition(batched, eqx.is_array)
    s_arr, s_static = eqx.partition(shared, eqx.is_array)
    static_out = []

    def local(b, count, s):
        statics = []

        def prepare(b):
            a = _merge(eqx.combine(b, b_static), eqx.combine(s, s_static))
            problem = _problem(a["system"], a["q0"], a["qdot0"], p0=a["p0"], inputs=a["inputs"], **kwargs)
            arrays, static = eqx.partition(problem, eqx.is_array)
            statics.append(static)  # trace-time side channel: the problem's static part
            return arrays

        arrays = jax.vmap(prepare)(b)
        per = eqx.combine({k: arrays[k] for k in _PER_ELEMENT}, {k: statics[0][k] for k in _PER_ELEMENT})
        common = [{k: v for k, v in tree.items() if k not in _PER_ELEMENT} for tree in (arrays, statics[0])]
        common = eqx.combine(jax.tree.map(lambda x: x[0], common[0]), common[1])  # equal in every row
        dynamics, stabilization = common["dynamics"], common["stabilization"]
        N = per["y0"].shape[-1] // 2  # y = (q, q̇) or (q, p)

        def vector_field(t, y, args):
            return dynamics(t, y, (args[0], args[1], stabilization))

        def condition(t, y, args):
            return singularity_condition(args[0], y, N, args[2], dynamics.linear_solver)

        saved = integrate_pool(
            vector_field,
            condition if common["stop_at_singularity"] else None,
            SINGULARITY_ROOT_FINDER,
            common["solver"],
            common["controller"],
            common["t0"],
            common["t1"],
            common["ts"],
            common["dt0"],
            common["max_steps"],
            per["y0"],
            (per["system"], per["inputs"], per["signs"]),
            min(lanes, per["y0"].shape[0]),
            count=count[0],
        )

        def assemble(system, inputs, y0, signs, saved_ts, saved_ys, code, num_steps):
            trajectory = _assemble(
                dynamics, system, inputs, y0, common["ts"], stabilization, signs, saved_ts, saved_ys, code,
                num_steps,
            )  # fmt: skip
            arrays, static = eqx.partition(trajectory, eqx.is_array)
            static_out.append(static)  # the Trajectory's static part
            return arrays

        return eqx.filter_vmap(assemble)(per["system"], per["inputs"], per["y0"], per["signs"], *saved)

    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(P(_AXIS), P(_AXIS), P()), out_specs=P(_AXIS), check_vma=False
    )
    arrays = sharded(b_arr, counts, s_arr)
    return eqx.combine(arrays, static_out[0])


def simulate_batch(
    system,
    q0,
    qdot0=None,
    *,
    p0=None,
    inputs=None,
    batch: str | Iterable[str] | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    devices: Sequence[jax.Device] | None = None,
    cost_hint=None,
    lanes: int = DEFAULT_LANES,
    **simulate_kwargs,
) -> Trajectory:
    """Simulate a batch of trajectories, each as `jaxsnake.simulate` would, jit-compiled
    once, in chunks, sharded over devices and integrated by a pool of lanes.

    Each device integrates its share of a chunk on `lanes` lanes (`integrate_pool`):
    a lane whose element ends takes the next one, so a chunk costs about the sum of its
    elements' steps rather than its slowest element's steps times its size (what a
    `vmap` of `diffeqsolve` costs); the steps are diffrax's own, so element i equals
    `simulate` on element i to round-off.

    **Which arguments are batched** (`batch`): a name or a sequence of names among
    `"system"`, `"q0"`, `"qdot0"`, `"p0"`, `"inputs"`. A batched argument is a PyTree
    every array leaf of which has a leading batch axis of the same size B (e.g. a
    `Snakeboard(SnakeboardParams(m=ms, r=rs, J0=..., J1=...))` with `ms.shape == (B,)`, a
    `PrescribedShape(SinusoidalGait(amplitude=(B, 2), omega=(B, 2), phase=(B, 2)))`);
    the other arguments are shared by all elements. To batch only some leaves of a
    PyTree, broadcast the others, e.g. `jax.tree.map(lambda x: jnp.broadcast_to(x,
    (B,) + x.shape), params)`. `batch=None` (default) batches the initial conditions
    `q0`, `qdot0`, `p0` that are given with two dimensions (B, N).

    **Arguments:**
    - `system`, `q0`, `qdot0`, `p0`, `inputs`: as for `simulate`, with a batch axis where
      batched.
    - `chunk_size`: trajectories per call (default `DEFAULT_CHUNK_SIZE`, at most B),
      rounded up to a multiple of the number of devices; it bounds the memory of the
      outputs. The last chunk is padded (and the padding skipped), so one compilation
      serves every chunk.
    - `lanes`: trajectories each device integrates at once (default `DEFAULT_LANES`).
      More lanes amortise the per-step overhead; at the end of a chunk the last few
      running elements move to a pool of `lanes // 8`.
    - `progress`: a tqdm progress bar on the host, advanced after each chunk.
    - `devices`: the devices to shard each chunk over (default `jax.devices()`: every
      GPU of a machine, or every device of every host after `jax.distributed.initialize`;
      on CPU, `XLA_FLAGS=--xla_force_host_platform_device_count=K` or
      `jax.config.update("jax_num_cpu_devices", K)` before JAX starts makes K devices).
    - `cost_hint`: `None`, an array (B,) of estimated costs (e.g. expected step counts),
      or `"speed"` (the largest |q̇₀| (or |p₀|) of each element). The batch is then
      integrated costliest first, which keeps the lanes busy to the end of each chunk,
      and each chunk is dealt to the devices back and forth (`_deal`) so that they get
      similar shares. Results come back in the original order, unchanged.
    - `**simulate_kwargs`: everything else `simulate` takes (`t1`, `t0`, `ts`, `model`,
      `formulation`, `solver`, `stepsize_controller`, `rtol`, `atol`, `dt0`, `adjoint`,
      `max_steps`, `stop_at_singularity`, `stabilization`, `linear_solver`), shared by
      all elements. `linear_solver="schur"` is several times faster in a batch on CPU.

    **Returns:** a `Trajectory` each array leaf of which has a leading axis B (element i
    equals `simulate` on element i of the batched arguments, to round-off).

    **Raises:** `ValueError` for an unknown or missing batched argument, batched leaves
    with different leading sizes or without a batch axis, an empty batch, a non-positive
    `chunk_size` or `lanes`, a constant step size without `dt0`, a `cost_hint` of the
    wrong shape, initial data with NaN/inf, a singular or (nonholonomic) inconsistent
    initial state (naming the first bad element), and everything `simulate` raises.
    """
    for name in simulate_kwargs:
        if name in _NOT_ALLOWED:
            raise ValueError(f"simulate_batch does not take {name}=")
    if "t1" not in simulate_kwargs:
        raise ValueError("simulate_batch needs the final time t1=")
    if qdot0 is None and p0 is None:
        raise ValueError("give the initial velocities qdot0 or the initial momenta p0")
    if qdot0 is not None and p0 is not None:
        raise ValueError("give qdot0 or p0, not both")
    if chunk_size is not None and (int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if int(lanes) != lanes or lanes < 1:
        raise ValueError(f"lanes must be a positive integer, got {lanes!r}")
    controller = simulate_kwargs.get("stepsize_controller")
    if controller is not None and not isinstance(controller, diffrax.AbstractAdaptiveStepSizeController):
        if simulate_kwargs.get("dt0") is None:
            raise ValueError("a stepsize_controller that is not adaptive needs dt0=")
    args = dict(
        system=_as_system(system),
        q0=_float_array(q0),
        qdot0=_float_array(qdot0),
        p0=_float_array(p0),
        inputs=inputs,
    )
    names = _batched_names(batch, args)
    B = _batch_size(args, names)
    _check_initial(args, names, simulate_kwargs)

    mesh = _make_mesh(devices)
    ndev = mesh.devices.size
    chunk = min(B, DEFAULT_CHUNK_SIZE if chunk_size is None else int(chunk_size))
    chunk = ndev * math.ceil(chunk / ndev)

    kwargs = dict(simulate_kwargs)
    b_sharding = NamedSharding(mesh, P(_AXIS))
    r_sharding = NamedSharding(mesh, P())
    arrays, static = eqx.partition(args, eqx.is_array)
    host = jax.tree.map(np.asarray, {n: arrays[n] for n in names})
    order = _order(cost_hint, args, B)
    if order is not None:
        host = jax.tree.map(lambda x: x[order], host)
    shared = {
        n: eqx.combine(jax.tree.map(lambda x: _to_global(x, r_sharding), arrays[n]), static[n])
        for n in BATCHABLE
        if n not in names
    }
    deal = _deal(chunk, ndev)
    undeal = np.argsort(deal)

    def chunk_args(start, stop):
        part = jax.tree.map(lambda x: _to_global(_slice_pad(x[start:stop], chunk)[deal], b_sharding), host)
        # the padding comes last on every device, which skips it
        counts = (deal < stop - start).reshape(ndev, -1).sum(axis=1).astype(np.int32)
        return {n: eqx.combine(part[n], static[n]) for n in names}, _to_global(counts, b_sharding)

    from tqdm.auto import tqdm

    pieces = []
    with tqdm(total=B, desc="simulate_batch", unit="traj", disable=not progress) as bar:
        for start in range(0, B, chunk):
            stop = min(start + chunk, B)
            part, counts = chunk_args(start, stop)
            out = _run_chunk(part, counts, shared, kwargs, mesh, lanes)
            arrays, template = eqx.partition(out, eqx.is_array)
            pieces.append(jax.tree.map(lambda x: _to_host(x)[undeal][: stop - start], arrays))
            bar.update(stop - start)
    inverse = None if order is None else np.argsort(order)

    def gather(*xs):
        x = np.concatenate(xs)
        return jnp.asarray(x if inverse is None else x[inverse])

    return eqx.combine(jax.tree.map(gather, *pieces), template)


def _order(cost_hint, args: dict, B: int):
    """The order in which to integrate the batch, costliest first (or `None`)."""
    if cost_hint is None:
        return None
    if isinstance(cost_hint, str):
        if cost_hint != "speed":
            raise ValueError(
                f"cost_hint must be None, 'speed' or an array of shape ({B},), got {cost_hint!r}"
            )
        v = args["qdot0"] if args["qdot0"] is not None else args["p0"]
        v = np.asarray(v)
        if v.ndim != 2:
            return None  # the velocities are shared: nothing to sort by
        cost_hint = np.max(np.abs(v), axis=1)
    hint = np.asarray(cost_hint, dtype=float)
    if hint.shape != (B,) or not np.all(np.isfinite(hint)):
        raise ValueError(f"cost_hint must be a finite array of shape ({B},), got shape {hint.shape}")
    return np.argsort(-hint, kind="stable")


def _deal(size: int, ndev: int) -> np.ndarray:
    """The permutation of a chunk's rows that deals them to the devices (`shard_map`
    gives each device a contiguous slice) back and forth, 0, 1, …, ndev − 1, ndev − 1,
    …, 0, 0, 1, …: after a `cost_hint` (costliest first) every device gets a similar
    share of the costly elements, in the chunk's order."""
    rounds = np.arange(size).reshape(size // ndev, ndev)
    rounds[1::2] = rounds[1::2, ::-1]
    return rounds.T.reshape(-1)
