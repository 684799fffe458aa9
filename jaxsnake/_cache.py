"""The persistent compilation cache: compiled solves reused across processes.

`enable_compilation_cache(path=None)` points JAX's persistent compilation cache
(`jax_compilation_cache_dir`) at a per-user directory (default `default_cache_dir()`:
`$XDG_CACHE_HOME/jaxsnake/jax`, else `~/.cache/jaxsnake/jax`). The command line and the
shipped notebooks call it; a plain `import jaxsnake` does not, and writes nothing to disk.

The environment variable `JAXSNAKE_CACHE_DIR` overrides both:
- `JAXSNAKE_CACHE_DIR=PATH`: the cache is switched on at `import jaxsnake` (for any
  program) in PATH, and `enable_compilation_cache()` without a path uses PATH too;
- `JAXSNAKE_CACHE_DIR=off` (or `0`, `false`, `no`, `none`, empty): jaxsnake never switches
  the cache on, not even from the CLI or an explicit `enable_compilation_cache(path)`.
  (A cache the user set up through JAX itself, e.g. `JAX_COMPILATION_CACHE_DIR`, is left
  alone.)

A directory that cannot be created or written gives one warning line on stderr, and the
run goes on uncached. JAX reads an entry it cannot decompress or deserialise as a miss
(with a warning) and compiles again, so a corrupt entry costs a compilation, not a run.
The cache is trusted code: do not point it at a directory others can write to.

Beside JAX's entries, `_programs` keeps the traced programs of jaxsnake's solves in the
subdirectory `programs` (a warm process then skips their trace too;
`JAXSNAKE_PROGRAM_CACHE=off` keeps only the executables).
"""

import os
import sys
import tempfile
from pathlib import Path

ENV_VAR = "JAXSNAKE_CACHE_DIR"
OFF_VALUES = ("off", "0", "false", "no", "none", "")

# Every entry is written, the small programs of eager code included: on XLA:CPU even a
# single operation takes tens of milliseconds to compile, and about 2 ms to load (669
# small programs: 25-26 s compiled, 1.6 s loaded; 2026-12-25). With JAX's default (1 s)
# or 0.1 s, a warm process compiled all of them again.
MIN_COMPILE_TIME_SECS = 0.0

_enabled_path: Path | None = None


def default_cache_dir() -> Path:
    """`$XDG_CACHE_HOME/jaxsnake/jax`, or `~/.cache/jaxsnake/jax`."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxsnake" / "jax"


def cache_disabled_by_env() -> bool:
    """True when `JAXSNAKE_CACHE_DIR` is set to `off` (or another off value)."""
    value = os.environ.get(ENV_VAR)
    return value is not None and value.strip().lower() in OFF_VALUES


def _warn(message: str) -> None:
    print(f"jaxsnake: warning: {message}", file=sys.stderr)


def _writable_dir(path: Path) -> str | None:
    """None if `path` is (or could be made) a writable directory, else why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        return "not a directory"
    except OSError as err:
        return err.strerror or type(err).__name__
    if not path.is_dir():
        return "not a directory"
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
    except OSError as err:
        return err.strerror or type(err).__name__
    return None


def enable_compilation_cache(path=None) -> Path | None:
    """Switch on JAX's persistent compilation cache in `path` (default: `$JAXSNAKE_CACHE_DIR`
    if set, else a cache directory already set through JAX (`JAX_COMPILATION_CACHE_DIR`),
    else `default_cache_dir()`), so that later processes load the compiled solves instead
    of compiling them again.

    Call it early (before the first integration: JAX decides once per process whether it
    uses a cache; jaxsnake resets that decision here, so a call after some compilations
    still takes effect for the following ones).

    **Returns:** the cache directory, or `None` when the cache stays off: `JAXSNAKE_CACHE_DIR`
    is `off`, or the directory is unusable (not a directory, not writable; one warning
    line on stderr, and the run goes on uncached).
    """
    global _enabled_path
    if cache_disabled_by_env():
        return None
    if path is None and not os.environ.get(ENV_VAR):
        import jax

        if jax.config.jax_compilation_cache_dir:  # set up through JAX itself: keep it
            return Path(jax.config.jax_compilation_cache_dir)
    if path is None:
        path = os.environ.get(ENV_VAR) or default_cache_dir()
    path = Path(path).expanduser().resolve()
    if _enabled_path == path:
        return path
    why = _writable_dir(path)
    if why is not None:
        _warn(f"compilation cache off: cannot use {path} ({why}); running uncached")
        return None

    import jax
    from jax.experimental.compilation_cache import compilation_cache as _cc

    jax.config.update("jax_compilation_cache_dir", str(path))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_SECS)
    # JAX checks once per process whether a cache is in use (at the first compilation)
    # and binds it to the directory of that moment; start that over for this one.
    _cc.reset_cache()
    _enabled_path = path
    return path


def compilation_cache_dir() -> Path | None:
    """The directory `enable_compilation_cache` switched on in this process, or `None`."""
    return _enabled_path


def enable_from_env() -> None:
    """At import: `JAXSNAKE_CACHE_DIR=PATH` switches the cache on in PATH."""
    value = os.environ.get(ENV_VAR)
    if value is not None and not cache_disabled_by_env():
        enable_compilation_cache(value)
