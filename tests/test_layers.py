"""The import graph of the package against the layers of the design (README "Layout").

Oracle: the layer table, written down here independently of the code: every import
statement of every module (function-level imports included) is resolved to the module
it names and checked against it. Two rules:

1. a module imports only from its own layer or the layers below it (mechanics ← inputs ←
   systems ← simulation ← optimize | analysis ← plotting | thesis | cli), and only the
   package's `__init__` imports the package itself;
2. no private reach-ins: a private module (`_name`) is imported only from inside its own
   subpackage, and no module imports another module's private `_names`.
"""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1] / "jaxsnake"

LAYER = {
    "_files": 0,  # atomic file writes: standard library only
    "_version": 0,
    "_cache": 0,  # JAX's persistent compilation cache: jax only
    "_xla": 0,  # XLA:CPU's loop kernels (XLA_FLAGS at import): jax only
    "_run_once": -1,  # the compiler options of programs that run once (mechanics uses it): jax only
    "_programs": 0.5,  # traced programs kept beside the compilation cache: jax, equinox, _cache, _files
    "mechanics": 0,
    "inputs": 1,
    "systems": 2,
    "simulation": 3,
    "optimize": 4,
    "analysis": 4,
    "plotting": 5,
    "thesis": 6,
    "cli": 7,
    "__main__": 8,  # `python -m jaxsnake`: the command line
}


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            yield path, ".".join(parts[:-1]), True
        else:
            yield path, ".".join(parts), False


def _imports(path, module, is_package):
    """(imported module, imported name or None, line) for every import in the file."""
    package = module if is_package else module.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "jaxsnake":
                    yield alias.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "jaxsnake":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if (ROOT.parent / (sub.replace(".", "/") + ".py")).exists() or (
                    ROOT.parent / sub.replace(".", "/")
                ).is_dir():
                    yield sub, None, node.lineno  # `from pkg import module`
                else:
                    yield target, alias.name, node.lineno


def _layer(module: str):
    parts = module.split(".")
    return None if len(parts) == 1 else LAYER[parts[1]]


EDGES = [
    (str(path.relative_to(ROOT.parent)), module, target, name, line)
    for path, module, is_package in _modules()
    for target, name, line in _imports(path, module, is_package)
]


def test_every_module_has_a_layer():
    """Oracle: the layer table covers every subpackage and top-level module."""
    tops = {m.split(".")[1] for _, m, _ in _modules() if "." in m}
    assert tops <= set(LAYER), tops - set(LAYER)
    assert len(EDGES) > 100  # the walk sees the package's imports


@pytest.mark.parametrize("where, module, target, name, line", EDGES, ids=lambda x: str(x))
def test_import_respects_the_layers(where, module, target, name, line):
    """Oracle: rule 1 of the module docstring."""
    own, other = _layer(module), _layer(target)
    if module == "jaxsnake":
        return  # the package's __init__ re-exports everything
    assert other is not None, f"{where}:{line} imports the top-level package jaxsnake"
    same = module.split(".")[1] == target.split(".")[1]
    assert same or other < own, f"{where}:{line}: layer {own} imports {target} (layer {other})"


@pytest.mark.parametrize("where, module, target, name, line", EDGES, ids=lambda x: str(x))
def test_no_private_reach_ins(where, module, target, name, line):
    """Oracle: rule 2 of the module docstring."""
    parts = target.split(".")
    private = [i for i, p in enumerate(parts) if p.startswith("_")]
    if private:
        owner = ".".join(parts[: private[0]])
        assert module == owner or module.startswith(owner + "."), (
            f"{where}:{line} imports the private module {target} from outside {owner}"
        )
    if name is not None:
        assert not name.startswith("_") or name == "__version__", f"{where}:{line} imports private {name}"
