"""Loop kernels: XLA:CPU compiles a whole while loop into one kernel.

XLA:CPU runs each fusion of a compiled program as a kernel of its own. The step of a
batch's lane pool (`simulate_batch`) is a while loop of about 730 small fusions, so on a
CPU its cost was their dispatch, not their arithmetic (issue 10: about 34 µs a step on
one lane, against 3 µs for a hand-written numba loop). XLA:CPU can instead compile a
while loop, body and all, into a single kernel ("small while-loop hoisting"), but by
default only loops that touch less than 1 KiB. jaxsnake raises that bound to
`LOOP_KERNEL_BYTES`, through `XLA_FLAGS`:

    --xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000

It does so when this module is imported (by `import jaxsnake`), and only where that can
take effect and nothing else is overridden: the option is added unless

- `JAXSNAKE_LOOP_KERNELS=off` (or `0`, `false`, `no`) is set;
- `XLA_FLAGS` already sets `xla_backend_extra_options` (the user's choice is kept);
- JAX's backends have already started (XLA reads `XLA_FLAGS` once, when its first
  backend starts; `import jaxsnake` first, or set the flag yourself).

What it changes: a loop is compiled into one kernel only if it contains no scatter,
sort, custom call (e.g. LAPACK's LU in `jnp.linalg.solve`) and no matrix product that
XLA hands to Eigen. jaxsnake's pool is written to qualify (`simulation._pool`); the
solves of `simulate` call LAPACK and keep XLA's usual kernels. A loop compiled this way
can compute transcendental functions with other code than XLA's fused kernels, so its
results can differ from the usual ones in the last bits (never beyond round-off; the
batch still equals `simulate` to 1e-12, `tests/test_batch.py`), and such a loop takes
longer to compile. The setting reaches every program of the process, the user's own
included, and child processes that inherit the environment. GPUs are not affected.

One option jaxsnake warns about: `--xla_cpu_use_fusion_emitters=false` (XLA:CPU's older
elemental emitter, which compiles faster). With it, two of jaxlib's batched LAPACK calls
(e.g. the LU of a `vmap` of linear solves, as in a `vmap` of `simulate` or
`drive_grid_search`) can run at once on both threads of XLA:CPU's intra-op pool, each
waiting for parts it queued on that full pool: the program never finishes (measured: the
drive task's grid search hung in 5 of 15 fresh processes with it, none of 13 without).
`import jaxsnake` warns once (`RuntimeWarning`) where `XLA_FLAGS` sets it.
"""

import os
import re
import shlex
import warnings

ENV_VAR = "JAXSNAKE_LOOP_KERNELS"
OFF_VALUES = ("off", "0", "false", "no")
OPTION = "xla_cpu_small_while_loop_byte_threshold"
LOOP_KERNEL_BYTES = 1_000_000_000
FLAG = f"--xla_backend_extra_options={OPTION}={LOOP_KERNEL_BYTES}"

_state: str = "not set up"


def loop_kernel_flags(xla_flags: str | None, setting: str | None) -> tuple[str | None, str]:
    """What `XLA_FLAGS` should become for the loop kernels, and why.

    **Arguments:** `xla_flags` the current `XLA_FLAGS` (or `None`); `setting` the value
    of `JAXSNAKE_LOOP_KERNELS` (or `None`).

    **Returns:** `(new_flags, state)`: `new_flags` the value to set, or `None` to leave
    `XLA_FLAGS` as it is; `state` one of `"on"` (added), `"off"` (switched off by the
    environment), `"user"` (`XLA_FLAGS` already sets `xla_backend_extra_options`; on
    if that sets the option above 1 KiB).
    """
    if setting is not None and setting.strip().lower() in OFF_VALUES:
        return None, "off"
    flags = xla_flags or ""
    if "xla_backend_extra_options" in flags:
        return None, "user"
    return (f"{flags} {FLAG}".strip(), "on")


def _tokens(xla_flags: str) -> list[str]:
    try:
        return shlex.split(xla_flags)
    except ValueError:  # unbalanced quotes: XLA splits on whitespace
        return xla_flags.split()


def _user_threshold(xla_flags: str) -> int | None:
    """The byte bound that the user's `XLA_FLAGS` sets, if any."""
    for token in _tokens(xla_flags):
        match = re.fullmatch(r"--xla_backend_extra_options=(.*)", token)
        if match:
            for entry in match.group(1).split(","):
                key, _, value = entry.partition("=")
                if key.strip() == OPTION and re.fullmatch(r"\s*[0-9]+\s*", value):
                    return int(value)
    return None


def enable_loop_kernels_from_env() -> str:
    """At import: add the loop-kernel option to `XLA_FLAGS` where it can still take
    effect (see the module's docstring). Returns the state, as `loop_kernels()` does."""
    global _state
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        flags = os.environ.get("XLA_FLAGS", "")
        _state = "user" if "xla_backend_extra_options" in flags else "too late"
        return _state
    new_flags, _state = loop_kernel_flags(os.environ.get("XLA_FLAGS"), os.environ.get(ENV_VAR))
    if new_flags is not None:
        os.environ["XLA_FLAGS"] = new_flags
    return _state


def loop_kernels() -> bool:
    """Whether XLA:CPU compiles loops such as the batch pool's into single kernels in
    this process: set by `import jaxsnake` (state `"on"`), or by the user's own
    `XLA_FLAGS` with a bound above 1 KiB. False where `JAXSNAKE_LOOP_KERNELS=off` or
    where JAX's backends had started before `import jaxsnake`."""
    if _state == "on":
        return True
    if _state in ("user", "too late"):
        bound = _user_threshold(os.environ.get("XLA_FLAGS", ""))
        return bound is not None and bound > 1024
    return False


EMITTER_OPTION = "xla_cpu_use_fusion_emitters"
EMITTER_WARNING = (
    "XLA_FLAGS sets --xla_cpu_use_fusion_emitters=false: with XLA:CPU's older emitter a program "
    "that runs two batched LAPACK solves at once (a vmap of simulate, drive_grid_search) can "
    "deadlock and never finish (jaxsnake._xla; README, 'Compile time')"
)


def elemental_emitter(xla_flags: str | None) -> bool:
    """Whether `xla_flags` (a value of `XLA_FLAGS`) switches XLA:CPU's fusion emitters off,
    `--xla_cpu_use_fusion_emitters=false` (or `=0`); the last occurrence counts, as in XLA."""
    value = None
    for token in _tokens(xla_flags or ""):
        match = re.fullmatch(rf"--{EMITTER_OPTION}(?:=(.*))?", token)
        if match:
            value = (match.group(1) or "true").strip().lower()
    return value in ("false", "0")


def warn_about_elemental_emitter() -> bool:
    """At import: one `RuntimeWarning` where `XLA_FLAGS` selects the older emitter (see the
    module). Returns whether it warned."""
    if not elemental_emitter(os.environ.get("XLA_FLAGS")):
        return False
    warnings.warn(EMITTER_WARNING, RuntimeWarning, stacklevel=2)
    return True


enable_loop_kernels_from_env()
warn_about_elemental_emitter()
