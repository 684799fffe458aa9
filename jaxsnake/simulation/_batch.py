"""`simulate_batch`: many trajectories in one jit-compiled call, chunked and sharded.

The batch runs inside `jax.shard_map` over a one-axis device `Mesh` ("batch"): each
device sets up its slice of a chunk as `simulate` would (`vmap`), integrates it on its
own pool of lanes (`_pool.integrate_pool`, no cross-device synchronisation per step),
and assembles the trajectories; chunks run one after the other with a progress bar on
the host in between. Every element's `SimulationProblem` is made before, by the checks
and the compiled initial state of `simulate` (`_problem`), vmapped over the batch.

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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from .._run_once import COMPILER_OPTIONS as RUN_ONCE_COMPILER_OPTIONS
from .._xla import loop_kernels
from ..inputs import AbstractInput
from ..mechanics import as_float
from ._events import SINGULARITY_ROOT_FINDER, singularity_condition
from ._options import SimulationOptions
from ._pool import integrate_pool
from ._problem import (
    SimulationProblem,
    as_system_or_raise,
    check_arguments,
    check_initial_state,
    check_state_finite,
    control_argument,
    initial_state,
)
from ._simulate import with_options_signature
from ._trajectory import Trajectory, assemble_trajectory

BATCHABLE = ("system", "q0", "qdot0", "p0", "control")
"""The arguments of `simulate_batch` that can carry a batch axis."""

DEFAULT_CHUNK_SIZE = 1024
"""Trajectories per chunk when `chunk_size` is not given (rounded up to a multiple of
the number of devices)."""

DEFAULT_LANES = 32
"""Elements each device integrates at once (its pool's lanes, see `integrate_pool`),
where the pool's loop runs as XLA's usual kernels (a GPU; a CPU without loop kernels)."""

CPU_LOOP_KERNEL_LANES = 1
"""Lanes of each CPU device's pool where XLA:CPU compiles the pool's loop into one
kernel (`jaxsnake.loop_kernels()`): a step then costs its arithmetic, which grows with
the lanes, instead of ~730 kernel dispatches, which did not; one lane a device (the
elements one after the other, as a numba loop runs them) was the fastest and the
quickest to compile (thesis benchmark, 2 devices: 1,934 and 2,414 traj/s on its two sets
against 1,650 and 1,989 with 4 lanes and 1,371 and 1,722 with 32; compile 19 s, 38 s
and 72 s)."""


CPU_STATE_MULTIPLE = 4
"""A CPU device's pool pads the state to a multiple of this many entries (float64 in
one AVX2 vector; `integrate_pool`'s `multiple`)."""


def _platform(devices) -> str | None:
    """The platform of every device (the pool then traces only its form for it), or
    `None` for a mixed set."""
    platforms = {d.platform for d in devices}
    return platforms.pop() if len(platforms) == 1 else None


def _all_cpus(devices) -> bool:
    return _platform(devices) == "cpu"


def state_multiple(devices) -> int:
    """`CPU_STATE_MULTIPLE` where every device is a CPU, else 1 (a GPU's lanes are its
    vectors, and padding would only add work)."""
    return CPU_STATE_MULTIPLE if _all_cpus(devices) else 1


def default_lanes(devices) -> int:
    """`CPU_LOOP_KERNEL_LANES` where every device is a CPU and loop kernels are on, else
    `DEFAULT_LANES`."""
    if loop_kernels() and _all_cpus(devices):
        return CPU_LOOP_KERNEL_LANES
    return DEFAULT_LANES


_AXIS = "batch"


def _batched_names(batch, args: dict) -> tuple[str, ...]:
    """Names of the batched arguments; `None` means the initial conditions given with
    two dimensions (B, N)."""
    if batch is None:
        names = tuple(n for n in ("q0", "qdot0", "p0") if args[n] is not None and args[n].ndim == 2)
    else:
        names = (batch,) if isinstance(batch, str) else tuple(batch)
        names = tuple("control" if n == "inputs" else n for n in names)  # the former name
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


def _element(x, i: int = 0):
    # indexed on the host: an eager index of a JAX array compiles a program per shape
    return jax.tree.map(lambda leaf: np.asarray(leaf)[i] if eqx.is_array(leaf) else leaf, x)


class _Elements(eqx.Module):
    """What differs from element to element of a batch (leading axis B): the system and
    the control where batched (else `None`: shared), y0 and the indicator signs."""

    system: object
    control: object
    y0: jax.Array
    signs: jax.Array


def _prepare(args: dict, names: tuple[str, ...], options: SimulationOptions) -> _Elements:
    """Every element's checked initial state, as `simulate` makes it (`_problem`): the
    argument checks on element 0 and on every element's values, the compiled initial
    state vmapped over the batch, and its checks naming the first bad element."""
    for n in ("q0", "qdot0", "p0"):
        check_state_finite(args[n], n, batched=n in names)
    first = {n: (_element(args[n]) if n in names else args[n]) for n in BATCHABLE}
    check_arguments(first["system"], first["q0"], first["qdot0"], first["p0"], first["control"], options)
    axes = tuple(0 if n in names else None for n in ("system", "control", "q0", "qdot0", "p0"))
    # one jit around the vmap: its axis moves are then in the one compiled program, which
    # runs once a call (`jaxsnake._run_once`)
    prepare = eqx.filter_jit(
        eqx.filter_vmap(initial_state, in_axes=axes + (None,)), compiler_options=RUN_ONCE_COMPILER_OPTIONS
    )
    state = prepare(args["system"], args["control"], args["q0"], args["qdot0"], args["p0"], options)
    check_initial_state(state, options, batched=True)
    return _Elements(
        system=args["system"] if "system" in names else None,
        control=args["control"] if "control" in names else None,
        y0=state.y0,
        signs=state.signs,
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


@eqx.filter_jit
def _run_chunk(
    elements: _Elements, counts, shared: tuple, options: SimulationOptions, mesh: Mesh, lanes: int
):
    """One chunk, inside `shard_map` so that each device runs its own slice: the slice
    integrated by a pool of `lanes` lanes (`integrate_pool`, the steps of `diffeqsolve`),
    and each element's `Trajectory` assembled as `simulate` does. `shared` holds the
    system and control where they are not batched. Returns the batched `Trajectory` (its
    non-array parts are static outputs of the jit)."""
    e_arr, e_static = eqx.partition(elements, eqx.is_array)
    s_arr, s_static = eqx.partition(shared, eqx.is_array)
    # the options' arrays (times, tolerances) enter as replicated inputs, not as values
    # closed over from outside: a time from t0 and one from a step would then have the
    # same type, and the jitted right-hand side is traced and compiled once, not twice
    o_arr, o_static = eqx.partition(options, eqx.is_array)
    static_out = []

    def local(e, count, s, o):
        e = eqx.combine(e, e_static)
        shared_system, shared_control = eqx.combine(s, s_static)
        options = eqx.combine(o, o_static)
        Q = e.y0.shape[0]
        spread = lambda x: jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (Q,) + leaf.shape), x)  # noqa: E731
        system = e.system if e.system is not None else spread(shared_system)
        control = e.control if e.control is not None else spread(shared_control)
        problem = SimulationProblem(system, control, e.y0, e.signs, options)
        dynamics, N = problem.dynamics, e.y0.shape[-1] // 2  # y = (q, q̇) or (q, p)

        # what all elements share stays out of the lanes' arguments: loop-invariant
        def own(args):
            s = shared_system if e.system is None else args[0]
            c = shared_control if e.control is None else args[1]
            return s, c

        def vector_field(t, y, args):
            s, c = own(args)
            return dynamics(t, y, (s, c, options.stabilization))

        def condition(t, y, args):
            system = own(args)[0]
            return singularity_condition(system, y, N, args[2], options.linear_solver, options.scalarize)

        saved = integrate_pool(
            vector_field,
            condition if options.stop_at_singularity else None,
            SINGULARITY_ROOT_FINDER,
            options.solver,
            options.stepsize_controller,
            options.t0,
            options.t1,
            options.ts,
            options.dt0,
            options.max_steps,
            e.y0,
            (e.system, e.control, e.signs),
            min(lanes, Q),
            count=count[0],
            multiple=state_multiple(mesh.devices.flat),
            platform=_platform(mesh.devices.flat),
            # the margins are positive at t0: `check_initial_state` raises where they are not
            sign_at_t0=1.0,
        )

        def assemble(system, control, y0, signs, saved_ts, saved_ys, code, num_steps):
            one = SimulationProblem(system, control, y0, signs, options)
            trajectory = assemble_trajectory(one, saved_ts, saved_ys, code, num_steps)
            arrays, static = eqx.partition(trajectory, eqx.is_array)
            static_out.append(static)  # trace-time side channel: the Trajectory's static part
            return arrays

        return eqx.filter_vmap(assemble)(system, control, e.y0, e.signs, *saved)

    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(P(_AXIS), P(_AXIS), P(), P()), out_specs=P(_AXIS), check_vma=False
    )
    arrays = sharded(e_arr, counts, s_arr, o_arr)
    return eqx.combine(arrays, static_out[0])


def simulate_batch(
    system,
    q0,
    qdot0=None,
    *,
    p0=None,
    control: AbstractInput | None = None,
    inputs: AbstractInput | None = None,
    batch: str | Iterable[str] | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    devices: Sequence[jax.Device] | None = None,
    cost_hint=None,
    lanes: int | None = None,
    **options,
) -> Trajectory:
    """Simulate a batch of trajectories, each as `jaxsnake.simulate` would, jit-compiled
    once, in chunks, sharded over devices and integrated by a pool of lanes.

    Each device integrates its share of a chunk on `lanes` lanes (`integrate_pool`):
    a lane whose element ends takes the next one, so a chunk costs about the sum of its
    elements' steps rather than its slowest element's steps times its size (what a
    `vmap` of `diffeqsolve` costs); the steps are diffrax's own, so element i equals
    `simulate` on element i to round-off.

    **Which arguments are batched** (`batch`): a name or a sequence of names among
    `"system"`, `"q0"`, `"qdot0"`, `"p0"`, `"control"` (`"inputs"` is its deprecated
    former name). A batched argument is a PyTree
    every array leaf of which has a leading batch axis of the same size B (e.g. a
    `Snakeboard(SnakeboardParams(m=ms, r=rs, J0=..., J1=...))` with `ms.shape == (B,)`, a
    `PrescribedShape(SinusoidalGait(amplitude=(B, 2), omega=(B, 2), phase=(B, 2)))`);
    the other arguments are shared by all elements. To batch only some leaves of a
    PyTree, broadcast the others, e.g. `jax.tree.map(lambda x: jnp.broadcast_to(x,
    (B,) + x.shape), params)`. `batch=None` (default) batches the initial conditions
    `q0`, `qdot0`, `p0` that are given with two dimensions (B, N).

    **Arguments:**
    - `system`, `q0`, `qdot0`, `p0`, `control`: as for `simulate`, with a batch axis where
      batched.
    - `chunk_size`: trajectories per call (default `DEFAULT_CHUNK_SIZE`, at most B),
      rounded up to a multiple of the number of devices; it bounds the memory of the
      outputs. The last chunk is padded (and the padding skipped), so one compilation
      serves every chunk.
    - `lanes`: trajectories each device integrates at once (default `default_lanes`:
      one on CPUs with loop kernels, `jaxsnake.loop_kernels()`, else `DEFAULT_LANES`).
      Where each kernel is dispatched on its own (a GPU), more lanes amortise the
      per-step overhead; at the end of a chunk the last few running elements move to a
      pool of `lanes // 8`.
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
    - `**options`: the `SimulationOptions` that `simulate` takes (`t1`, `t0`, `ts`,
      `model`, `formulation`, `solver`, `stepsize_controller`, `rtol`, `atol`, `dt0`,
      `adjoint`, `max_steps`, `stop_at_singularity`, `stabilization`, `linear_solver`;
      not `progress_meter`), shared by all elements and checked as `simulate` checks
      them. `linear_solver="schur"` is several times faster in a batch on CPU.

    **Returns:** a `Trajectory` each array leaf of which has a leading axis B (element i
    equals `simulate` on element i of the batched arguments, to round-off).

    **Raises:** `ValueError` for an unknown or missing batched argument, batched leaves
    with different leading sizes or without a batch axis, an empty batch, a non-positive
    `chunk_size` or `lanes`, a `cost_hint` of the wrong shape, and everything `simulate`
    raises, through the same checks (`_problem`), naming the first bad element.

    **Example:** two Chaplygin sleighs sliding straight ahead at 1 and 2 m/s (θ̇ = 0, so
    they keep their speed: x(t) = v t):

    ```pycon
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> qdot0 = jnp.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])        # (B, n) = (2, 3)
    >>> traj = js.simulate_batch(js.ChaplyginSleigh(), jnp.zeros((2, 3)), qdot0, t1=1.0,
    ...                          ts=jnp.array([0.0, 1.0]), model="nonholonomic", progress=False)
    >>> traj.q.shape, traj.q[:, -1, 0].round(9).tolist()              # (B, T, n); x(1)
    ((2, 2, 3), [1.0, 2.0])

    ```
    """
    control = control_argument(control, inputs)
    if "progress_meter" in options:
        raise ValueError("simulate_batch does not take progress_meter= (it shows progress=)")
    if "t1" not in options:
        raise ValueError("simulate_batch needs the final time t1=")
    if chunk_size is not None and (int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if lanes is not None and (isinstance(lanes, bool) or int(lanes) != lanes or lanes < 1):
        raise ValueError(f"lanes must be a positive integer, got {lanes!r}")
    options = SimulationOptions(**options)
    args = dict(
        system=as_system_or_raise(system),
        q0=as_float(q0),
        qdot0=as_float(qdot0),
        p0=as_float(p0),
        control=control,
    )
    names = _batched_names(batch, args)
    B = _batch_size(args, names)
    elements = _prepare(args, names, options)

    mesh = _make_mesh(devices)
    ndev = mesh.devices.size
    lanes = default_lanes(mesh.devices.flat) if lanes is None else int(lanes)
    chunk = min(B, DEFAULT_CHUNK_SIZE if chunk_size is None else int(chunk_size))
    chunk = ndev * math.ceil(chunk / ndev)

    b_sharding = NamedSharding(mesh, P(_AXIS))
    r_sharding = NamedSharding(mesh, P())
    arrays, static = eqx.partition(elements, eqx.is_array)
    host = jax.tree.map(np.asarray, arrays)
    order = _order(cost_hint, args, B)
    if order is not None:
        host = jax.tree.map(lambda x: x[order], host)
    shared = tuple(None if n in names else args[n] for n in ("system", "control"))
    s_arr, s_static = eqx.partition(shared, eqx.is_array)
    shared = eqx.combine(jax.tree.map(lambda x: _to_global(x, r_sharding), s_arr), s_static)
    deal = _deal(chunk, ndev)
    undeal = np.argsort(deal)

    def chunk_args(start, stop):
        part = jax.tree.map(lambda x: _to_global(_slice_pad(x[start:stop], chunk)[deal], b_sharding), host)
        # the padding comes last on every device, which skips it
        counts = (deal < stop - start).reshape(ndev, -1).sum(axis=1).astype(np.int32)
        return eqx.combine(part, static), _to_global(counts, b_sharding)

    from tqdm.auto import tqdm

    pieces = []
    with tqdm(total=B, desc="simulate_batch", unit="traj", disable=not progress) as bar:
        for start in range(0, B, chunk):
            stop = min(start + chunk, B)
            part, counts = chunk_args(start, stop)
            out = _run_chunk(part, counts, shared, options, mesh, lanes)
            arrays, template = eqx.partition(out, eqx.is_array)
            pieces.append(jax.tree.map(_to_host, arrays))
            bar.update(stop - start)
    # where each element's row is in the chunks' outputs laid end to end: undealt, the
    # padding skipped, in the original order (one gather of each leaf instead of three)
    rows = (np.arange(0, B, chunk)[:, None] + undeal[None, :]).reshape(-1)[:B]
    if order is not None:
        rows = rows[np.argsort(order)]

    def gather(*xs):
        x = xs[0] if len(xs) == 1 else np.concatenate(xs)
        # `device_put`, not `jnp.asarray`: that compiles a program (`stage`) per shape
        return jax.device_put(x[rows])

    return eqx.combine(jax.tree.map(gather, *pieces), template)


with_options_signature(simulate_batch)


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
