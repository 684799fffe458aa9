"""Traced programs kept on disk: a warm process's first call without the trace.

JAX's persistent compilation cache (`_cache`) stores XLA's executables, but it finds one
by the lowered program, so every new process traces and lowers a function again before
it can look its executable up. For a `simulate` that trace is most of a warm first call
(about 60% of the cold one, issue 9). `cached_program(fn)` wraps an `eqx.filter_jit`
function so that, while jaxsnake's compilation cache is on, the lowered program itself
(a `jax.export` serialisation) is kept in `<cache dir>/programs`, under a key made of
everything the trace depends on:

- the arguments, each static part by its exact value (numbers by `repr`, strings, enums,
  classes and functions by module and qualified name, `eqx.Module`s field by field,
  closures by what they close over), each array that is an argument of the program (a
  leaf of `jax.tree.flatten`) by shape, dtype and weak type, and each array that is a
  constant of the trace (closed over, in a `functools.partial`, in a static field) by
  shape, dtype and a digest of its value;
- the versions of Python, JAX, jaxlib, NumPy and the libraries traced (diffrax, equinox,
  lineax, optimistix, optax, chex, jaxtyping), a digest of jaxsnake's own source files, the backend, JAX's
  settings that change a trace (`jax_enable_x64`, the matmul precision, the promotion
  rules, the PRNG) and equinox's run-time check mode.

A later process reads that program and calls it (`jax.export.deserialize`, then one
`jax.jit` of it, whose executable comes from the compilation cache): no trace of the
solve. Cold and warm processes call the same deserialised program.

A call goes the ordinary way, `fn(*args)`, when:
- the compilation cache is off (a plain `import jaxsnake`; `JAXSNAKE_CACHE_DIR=off`) or
  `JAXSNAKE_PROGRAM_CACHE=off` is set;
- an argument is a tracer (the caller's `jit`, `vmap` or `grad`) or an array placed on a
  device other than the default one, or JAX debugging (`jax_disable_jit`,
  `jax_debug_nans`, `jax_debug_infs`) is on;
- a static part cannot be named exactly: a function, class or `eqx.Module` of the
  user's own (its code is not in the key), or an object of an unknown type;
- `flatbuffers` (jax.export's serialisation) is not installed;
- the program cannot be exported (e.g. a host callback: a progress meter). That is
  remembered, in the process and by an empty `.refused` file beside the entries.

An entry that cannot be read (corrupt, truncated, from another format) is a miss: the
program is traced and exported again and the entry rewritten. Entries are pickles and
executable code, trusted like the compilation cache itself: do not point the cache at a
directory that others can write to. A library edited in place without a new version
number is not seen by the key: delete the directory (`programs` under the cache) then.
"""

import dataclasses
import enum
import functools
import hashlib
import importlib.metadata
import importlib.util
import os
import pickle
import sys
import types
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
from jax.sharding import SingleDeviceSharding

from . import _cache
from ._files import atomic_write_bytes

ENV_VAR = "JAXSNAKE_PROGRAM_CACHE"
OFF_VALUES = ("off", "0", "false", "no", "none")
FORMAT = 1
SUBDIRECTORY = "programs"

# The libraries whose versions are in the key, and so the packages whose code a key may
# name by module and qualified name: those and jaxsnake's own (digested file by file).
VERSIONED = (
    "jax",
    "jaxlib",
    "numpy",
    "diffrax",
    "equinox",
    "lineax",
    "optimistix",
    "optax",
    "chex",
    "jaxtyping",
)
NAMED_PACKAGES = frozenset({"jaxsnake", *VERSIONED})
NAMED_BUILTINS = frozenset({"builtins", "math", "operator"})
SCALARS = (bool, int, float, complex, str, bytes, type(None))


class Unnamed(Exception):
    """A static part of the arguments that a key cannot name exactly."""


# --- the key ---


def _named_module(module) -> bool:
    if not isinstance(module, str):
        return False
    top = module.split(".")[0]
    return top in NAMED_PACKAGES or top in NAMED_BUILTINS


def _qualified(x) -> str:
    module, name = getattr(x, "__module__", None), getattr(x, "__qualname__", None)
    if not _named_module(module) or not isinstance(name, str):
        raise Unnamed(f"{x!r:.80}")
    return f"{module}.{name}"


def _array(x, constant: bool) -> str:
    aval = f"{tuple(x.shape)}{np.dtype(x.dtype).str}{int(bool(getattr(x, 'weak_type', False)))}"
    if not constant:
        return f"A{aval}"  # an argument of the program: its value is not part of the trace
    # a constant of the trace (in a closure, a partial, a static field): by value
    return f"V{aval}{hashlib.sha256(np.ascontiguousarray(np.asarray(x)).tobytes()).hexdigest()}"


def _describe(x, out: list, depth: int = 0, constant: bool = False) -> None:
    """Append an exact description of `x` to `out`; `Unnamed` where there is none.

    `constant`: `x` is out of reach of `jax.tree.flatten` (closed over by a function, an
    argument of a `functools.partial`, a static field), so that its arrays are constants
    of the trace and enter the key by value; elsewhere arrays are arguments of the
    program and enter it by shape, dtype and weak type."""
    if depth > 64:
        raise Unnamed("nested too deeply")
    d = depth + 1
    if isinstance(x, jax.core.Tracer):
        raise Unnamed("a tracer")
    if isinstance(x, (jax.Array, np.ndarray, np.generic)):
        out.append(_array(x, constant))
    elif isinstance(x, SCALARS):
        out.append(f"{type(x).__name__}:{x!r}")
    elif isinstance(x, np.dtype):
        out.append(f"dtype:{x.str}")
    elif isinstance(x, enum.Enum):
        out.append(f"E:{_qualified(type(x))}.{x.name}")
    elif isinstance(x, (tuple, list)):
        out.append(f"{type(x).__name__}{len(x)}(")
        if type(x) not in (tuple, list):  # a namedtuple
            out.append(_qualified(type(x)))
        for item in x:
            _describe(item, out, d, constant)
        out.append(")")
    elif isinstance(x, dict):
        if type(x) is not dict:
            raise Unnamed(f"a mapping of type {type(x).__qualname__}")
        out.append(f"dict{len(x)}(")
        for k in sorted(x, key=repr):
            _describe(k, out, d, True)
            _describe(x[k], out, d, constant)
        out.append(")")
    elif isinstance(x, type):
        out.append(f"T:{_qualified(x)}")
    elif isinstance(x, jax.tree_util.PyTreeDef):  # by the tree it describes, with 0 for its leaves
        out.append(f"treedef{x.num_leaves}(")
        _describe(jax.tree.unflatten(x, [0] * x.num_leaves), out, d, True)
        out.append(")")
    elif type(x) in (functools.partial, jax.tree_util.Partial):
        # jax's Partial is a PyTree (its arguments are leaves of the call); functools' is not
        inner = constant if isinstance(x, jax.tree_util.Partial) else True
        out.append(f"{type(x).__name__}(")
        _describe(x.func, out, d, True)
        _describe(x.args, out, d, inner)
        _describe(x.keywords, out, d, inner)
        out.append(")")
    elif isinstance(x, types.MethodType):
        out.append("method(")
        _describe(x.__func__, out, d, True)
        _describe(x.__self__, out, d, True)
        out.append(")")
    elif isinstance(x, types.FunctionType):
        out.append(f"F:{_qualified(x)}(")
        for cell in x.__closure__ or ():
            _describe(cell.cell_contents, out, d, True)
        _describe(x.__defaults__, out, d, True)
        _describe(x.__kwdefaults__, out, d, True)
        out.append(")")
    elif isinstance(x, (types.BuiltinFunctionType, np.ufunc)):
        out.append(f"B:{_qualified(x) if hasattr(x, '__qualname__') else x.__name__}")
    elif isinstance(x, eqx.Module) and type(x).__name__ == "_JitWrapper" and hasattr(x, "__wrapped__"):
        # an `eqx.filter_jit` function: inlined in the trace, named by what it wraps
        out.append("jit(")
        _describe(x.__wrapped__, out, d, True)
        out.append(")")
    elif isinstance(x, eqx.Module):
        out.append(f"M:{_qualified(type(x))}(")
        for field in dataclasses.fields(x):
            out.append(field.name)
            static = constant or bool(field.metadata.get("static", False))
            _describe(getattr(x, field.name, None), out, d, static)
        out.append(")")
    elif hasattr(x, "__wrapped__") and _named_module(type(x).__module__):
        # jax.custom_jvp / custom_vjp and other wrappers of a function
        out.append(f"W:{_qualified(type(x))}(")
        _describe(x.__wrapped__, out, d, True)
        out.append(")")
    else:
        raise Unnamed(f"an object of type {type(x).__qualname__}")


@functools.cache
def _serialisable() -> bool:
    return importlib.util.find_spec("flatbuffers") is not None


@functools.cache
def _source_digest() -> str:
    """SHA-256 of jaxsnake's own source files (paths and contents)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@functools.cache
def _versions() -> str:
    def version(name):
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "none"

    return ";".join(f"{name}={version(name)}" for name in VERSIONED)


def _environment() -> str:
    import equinox._errors as errors

    c = jax.config
    settings = (
        c.jax_enable_x64,
        c.jax_default_matmul_precision,
        c.jax_numpy_rank_promotion,
        c.jax_numpy_dtype_promotion,
        c.jax_default_prng_impl,
        getattr(errors, "EQX_ON_ERROR", "raise"),
    )
    python = sys.version_info[:2]
    return f"{FORMAT};py{python};{_versions()};src={_source_digest()};{jax.default_backend()};{settings}"


def program_key(fn, args) -> str:
    """The key of `fn`'s program for `args`: `_describe` of the function and the
    arguments, then `_environment()`.

    **Raises:** `Unnamed` where a static part cannot be named exactly (see the module)."""
    out: list = [_qualified(fn)]  # its code: in the source digest
    _describe(args, out)
    out.append(_environment())
    return "|".join(out)


# --- the entries ---


def program_directory() -> Path | None:
    """Where programs are kept in this process (`<compilation cache>/programs`), or `None`
    when the program cache is off (see the module)."""
    cache = _cache.compilation_cache_dir()
    if cache is None:
        return None
    if os.environ.get(ENV_VAR, "").strip().lower() in OFF_VALUES:
        return None
    if not _serialisable():
        return None
    return cache / SUBDIRECTORY


class _Program:
    """An exported program of this process: its jitted call, and how to rebuild the
    output (the array leaves' tree and the static parts)."""

    def __init__(self, name: str, exported, out_treedef, out_static):
        def run(*leaves):
            return exported.call(*leaves)

        run.__name__ = run.__qualname__ = name  # the compilation cache's entries are named after it
        # One placement for every call: jit keys its compilations on whether each argument
        # is committed to a device, and an optimiser's later rounds pass the committed
        # outputs of earlier ones, so its round was compiled afresh (10 s) twice more.
        self.call = jax.jit(run, in_shardings=SingleDeviceSharding(jax.devices()[0]))
        self.out_treedef = out_treedef
        self.out_static = out_static

    def __call__(self, leaves):
        arrays = self.call(*leaves)
        return eqx.combine(jax.tree.unflatten(self.out_treedef, arrays), self.out_static)


_programs: dict[str, _Program] = {}
_refused: set[str] = set()


def _entry_path(directory: Path, key: str) -> Path:
    return directory / (hashlib.sha256(key.encode()).hexdigest()[:40] + ".program")


def _write(path: Path, data: bytes) -> None:
    """Best effort: `data` at `path` (its folder made), atomically; silent on failure
    (an unwritable cache keeps its programs for this process only)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)
    except OSError:
        pass


def _load(name: str, path: Path, key: str) -> _Program | None:
    """The program stored at `path` for `key`, or `None` (missing, unreadable, corrupt,
    or another key's)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        entry = pickle.loads(data)
        if entry["format"] != FORMAT or entry["key"] != key:
            return None
        exported = jax.export.deserialize(bytearray(entry["exported"]))
        skeleton, out_static = entry["out"]
        return _Program(name, exported, jax.tree.structure(skeleton), out_static)
    except Exception:  # a corrupt entry is a miss
        return None


def _export(fn, leaves, treedef, static, path: Path, key: str) -> _Program | None:
    """Trace, lower and export `fn` at these arguments, store the entry at `path` (best
    effort) and return the program; `None` if it cannot be exported."""
    box = {}

    def flat(*leaves):
        out = fn(*eqx.combine(jax.tree.unflatten(treedef, leaves), static))
        out_dynamic, box["static"] = eqx.partition(out, eqx.is_array)
        arrays, box["treedef"] = jax.tree.flatten(out_dynamic)
        return arrays

    flat.__name__ = flat.__qualname__ = f"export_{fn.__name__}"

    try:
        data = jax.export.export(jax.jit(flat))(*leaves).serialize()
    except Exception:  # host callbacks, custom calls without a stable form, ...
        return None
    exported = jax.export.deserialize(data)  # cold and warm processes run the same program
    out_treedef = box["treedef"]
    program = _Program(fn.__name__, exported, out_treedef, box["static"])
    skeleton = jax.tree.unflatten(out_treedef, [0] * out_treedef.num_leaves)
    try:
        entry = pickle.dumps(
            {"format": FORMAT, "key": key, "exported": bytes(data), "out": (skeleton, box["static"])},
            protocol=pickle.HIGHEST_PROTOCOL,
        )
    except Exception:  # unpicklable static outputs: this process only
        return program
    _write(path, entry)
    return program


def _plain(leaves) -> bool:
    """True if every leaf is a concrete array on the default device (or a NumPy one)."""
    default = None
    for leaf in leaves:
        if isinstance(leaf, jax.core.Tracer):
            return False
        if isinstance(leaf, jax.Array):
            if default is None:
                default = jax.devices()[0]
            if not leaf.is_fully_addressable or leaf.devices() != {default}:
                return False
    return True


def _debugging() -> bool:
    c = jax.config
    return bool(c.jax_disable_jit or c.jax_debug_nans or c.jax_debug_infs)


def _find_or_export(fn, leaves, treedef, static, directory: Path, key: str) -> _Program | None:
    """The program of `key`: read from its entry, else exported (and its entry written);
    `None` where it cannot be exported, which is remembered (in the process, and by an
    empty `.refused` file beside the entries)."""
    if key in _refused:
        return None
    path = _entry_path(directory, key)
    refused = path.with_suffix(".refused")
    if refused.exists():
        _refused.add(key)
        return None
    program = _load(fn.__name__, path, key) or _export(fn, leaves, treedef, static, path, key)
    if program is None:
        _refused.add(key)
        _write(refused, b"")
    return program


def cached_program(fn, when=None):
    """`fn` (an `eqx.filter_jit` function of arrays and static parts, returning a PyTree)
    with its lowered program kept across processes, as the module describes. Same
    arguments, same results; where the program cache does not apply, `fn(*args)`.

    `when(*args)`, if given, says whether a call can be kept at all (e.g. its times were
    checked on the host, so its program has no host callbacks); where it is false the
    call goes the ordinary way without first trying, and failing, to export it."""

    @functools.wraps(fn)
    def call(*args):
        directory = program_directory()
        if directory is None or _debugging() or (when is not None and not when(*args)):
            return fn(*args)
        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        if not _plain(leaves):
            return fn(*args)
        try:
            key = program_key(fn, args)
        except Unnamed:
            return fn(*args)
        program = _programs.get(key)
        if program is None:
            program = _find_or_export(fn, leaves, treedef, static, directory, key)
            if program is None:
                return fn(*args)
            _programs[key] = program
        return program(leaves)

    return call
