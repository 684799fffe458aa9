"""The documentation site: `mkdocs build --strict`, every public name in the reference,
and the docstrings' examples run against the values they state.

The site builds in a subprocess started before the first test, and the two slowest
examples run in another, while the others run in this process. The public names are
taken from the package at test time (the modules of `jaxsnake/` and their re-exports),
not from the pages.
"""

import doctest
import importlib
import json
import os
import pkgutil
import re
import subprocess
import sys
import types
import warnings
from pathlib import Path

import griffe
import pytest

import jaxsnake
import jaxsnake.optimize
import jaxsnake.simulation
import jaxsnake.systems

ROOT = Path(__file__).resolve().parents[1]

# Every public module of the package and the page that documents it.
FRONT_ENDS = ("plotting", "thesis", "cli")
PUBLIC_MODULES = tuple(m.name for m in pkgutil.iter_modules(jaxsnake.__path__) if not m.name.startswith("_"))

# Public names without a docstring, each defined in a file that another branch is
# changing (the CLI, the optimisers); they are shown in the reference all the same. A
# name documented since must leave this set (the test says so).
KNOWN_UNDOCUMENTED: set[str] = set()

# The main entry points, each with an `Example` the test runs.
ENTRY_POINTS = {
    "simulate": jaxsnake.simulation.simulate,
    "simulate_batch": jaxsnake.simulation.simulate_batch,
    "GaitProblem.simulate": jaxsnake.optimize.GaitProblem.simulate,
    "initial_state_from_momenta": jaxsnake.systems.initial_state_from_momenta,
    "AbstractSystem": jaxsnake.systems.AbstractSystem,
    "Snakeboard": jaxsnake.systems.Snakeboard,
    "RollingDisk": jaxsnake.systems.RollingDisk,
    "Heisenberg": jaxsnake.systems.Heisenberg,
    "ChaplyginSleigh": jaxsnake.systems.ChaplyginSleigh,
}


def page_of(module: str) -> str:
    return "api/front-ends" if module in FRONT_ENDS else f"api/{module}"


def public_names(module: str) -> list[str]:
    """The public API of `jaxsnake.<module>`: a package's re-exports (every name of its
    namespace but modules and private names), or a plain module's own definitions and
    constants."""
    mod = importlib.import_module(f"jaxsnake.{module}")
    names = []
    for name, obj in vars(mod).items():
        if name.startswith("_") or isinstance(obj, types.ModuleType):
            continue
        if hasattr(mod, "__path__") or getattr(obj, "__module__", None) == mod.__name__ or name.isupper():
            names.append(name)
    return names


def run_examples(names) -> dict:
    """Run the docstring examples of the named entry points: for each, whether it has
    examples, whether each shows a value, and the failure report ("" if none)."""
    results = {}
    for name in names:
        obj = ENTRY_POINTS[name]
        module = sys.modules[obj.__module__]
        tests = [t for t in doctest.DocTestFinder().find(obj, name, module=module, globs={}) if t.examples]
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        report = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the thesis's parameters warn that they are unphysical
            for test in tests:
                runner.run(test, out=report.append)
        results[name] = {
            "has_examples": bool(tests),
            "every_example_shows_a_value": all(any(ex.want.strip() for ex in t.examples) for t in tests),
            "failures": runner.failures,
            "report": "".join(report),
        }
    return results


# The two slowest examples (each compiles an integration of its own) run in a second
# process, beside the site build, so that the file's examples use both cores.
IN_SUBPROCESS = ("GaitProblem.simulate", "simulate_batch")


def _start(args, env):
    return subprocess.Popen(
        args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


@pytest.fixture(scope="module", autouse=True)
def background(tmp_path_factory):
    """The site build and the slow examples, started at once, awaited on use."""
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, PYTHONPATH=str(ROOT), NO_MKDOCS_2_WARNING="1", MPLBACKEND="Agg")
    build = _start([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)], env)
    code = (
        "import json, sys; sys.path.insert(0, 'tests'); import test_docs; "
        f"print('RESULTS ' + json.dumps(test_docs.run_examples({list(IN_SUBPROCESS)!r})))"
    )
    examples = _start([sys.executable, "-c", code], env)
    done = {}

    def wait(name):
        if name not in done:
            proc = build if name == "site" else examples
            log, _ = proc.communicate(timeout=600)
            done[name] = (proc.returncode, log)
        return done[name]

    def site():
        rc, log = wait("site")
        return rc, log, out

    def slow_examples():
        rc, log = wait("examples")
        lines = [line for line in log.splitlines() if line.startswith("RESULTS ")]
        assert rc == 0 and lines, log[-4000:]
        return json.loads(lines[-1][len("RESULTS ") :])

    yield types.SimpleNamespace(site=site, slow_examples=slow_examples)
    for proc in (build, examples):
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.fixture
def site(background):
    return background.site


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_entry_point_examples_run(name, background):
    result = background.slow_examples()[name] if name in IN_SUBPROCESS else run_examples([name])[name]
    assert result["has_examples"], f"{name} has no Example (a >>> block) in its docstring"
    assert result["failures"] == 0, result["report"]
    # Each example shows a stated value to compare with, not just a call.
    assert result["every_example_shows_a_value"], name


def test_site_builds_strictly(site):
    rc, log, out = site()
    assert rc == 0, log[-4000:]
    assert (out / "index.html").is_file()
    pages = ["getting-started", "physics", "cli", "benchmarks", "adding-a-system", "api"]
    pages += [page_of(m) for m in PUBLIC_MODULES]
    pages += [f"examples/{nb.stem}" for nb in sorted((ROOT / "notebooks").glob("*.ipynb"))]
    missing = [p for p in pages if not (out / p / "index.html").is_file()]
    assert not missing, missing


def test_every_public_name_is_in_the_reference(site):
    rc, log, out = site()
    assert rc == 0, log[-4000:]
    html = {}
    absent = []
    for module in PUBLIC_MODULES:
        page = page_of(module)
        html.setdefault(page, (out / page / "index.html").read_text())
        absent += [
            f"jaxsnake.{module}.{name}"
            for name in public_names(module)
            if f'id="jaxsnake.{module}.{name}"' not in html[page]
        ]
    assert not absent, f"public names missing from the API reference: {absent}"

    # Each name of `jaxsnake` is the object of one layer's entry (or has its own on the
    # index), and is listed on the index.
    index = (out / "api" / "index.html").read_text()
    layers = [m for m in PUBLIC_MODULES if m not in FRONT_ENDS]
    for name, obj in vars(jaxsnake).items():
        if name.startswith("_") or isinstance(obj, types.ModuleType):
            continue
        homes = [m for m in layers if getattr(importlib.import_module(f"jaxsnake.{m}"), name, None) is obj]
        if homes:
            assert any(f'id="jaxsnake.{m}.{name}"' in html[page_of(m)] for m in homes), name
        else:  # defined by `jaxsnake` itself: documented on the index
            assert f'id="jaxsnake.{name}"' in index, f"jaxsnake.{name} is not documented"
        assert f"jaxsnake.{name}</code>" in index, f"jaxsnake.{name} is not listed on the API index"


def test_every_public_name_has_a_docstring():
    package = griffe.load(
        "jaxsnake",
        search_paths=[str(ROOT)],
        extensions=griffe.load_extensions("griffe_public_redundant_aliases"),
    )
    undocumented = set()
    for module in PUBLIC_MODULES:
        for name in public_names(module):
            doc = package[f"{module}.{name}"].docstring
            if doc is None or not doc.value.strip():
                undocumented.add(f"jaxsnake.{module}.{name}")
    layers = [importlib.import_module(f"jaxsnake.{m}") for m in PUBLIC_MODULES if m not in FRONT_ENDS]
    for name, obj in vars(jaxsnake).items():  # names `jaxsnake` defines itself
        if name.startswith("_") or isinstance(obj, types.ModuleType):
            continue
        if not any(getattr(layer, name, None) is obj for layer in layers):
            doc = package[name].docstring
            if doc is None or not doc.value.strip():
                undocumented.add(f"jaxsnake.{name}")
    assert undocumented <= KNOWN_UNDOCUMENTED, sorted(undocumented - KNOWN_UNDOCUMENTED)
    assert KNOWN_UNDOCUMENTED <= undocumented, (
        f"documented now, remove from KNOWN_UNDOCUMENTED: {sorted(KNOWN_UNDOCUMENTED - undocumented)}"
    )


def test_cli_page_lists_every_option(site):
    """The options on the CLI page are those of the parsers, command by command."""
    rc, log, out = site()
    assert rc == 0, log[-4000:]
    from jaxsnake import cli

    page = (out / "cli" / "index.html").read_text()
    page = page[page.index('id="options"') :]  # the generated lists, not the prose above
    sub = next(a for a in cli.build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(sub.choices) == set(cli.COMMANDS)
    for name, parser in sub.choices.items():
        assert re.search(f'id="jaxsnake-{name}(_[0-9]+)?"', page), name
        for action in parser._actions:
            for flag in action.option_strings:
                assert flag in page, f"jaxsnake {name} {flag} is not on the CLI page"


def _cells(path: Path):
    import nbformat

    return nbformat.read(path, as_version=4).cells


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb")))
def test_rendered_example_is_its_notebook_executed(name):
    """Oracle: the notebook's own cells. `docs/examples/NAME.ipynb`, what the site renders
    (never executing), holds exactly the cells of `notebooks/NAME.ipynb`, each code cell
    executed in order (1, 2, ...) without an error output, and a figure for each cell that
    draws one (`plt.`/`plot_` in its source). Rendered by `docs/_hooks/render_examples.py`."""
    source, rendered = _cells(ROOT / "notebooks" / name), _cells(ROOT / "docs" / "examples" / name)
    assert [(c.cell_type, c.source) for c in rendered] == [(c.cell_type, c.source) for c in source], (
        f"docs/examples/{name} differs from notebooks/{name}: run python docs/_hooks/render_examples.py"
    )
    code = [c for c in rendered if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    for cell in code:
        kinds = [o.get("output_type") for o in cell.outputs]
        assert "error" not in kinds, cell.source[:80]
        if re.search(r"\bplt\.|plot_\w+\(", cell.source):
            assert any("image/png" in o.get("data", {}) for o in cell.outputs), cell.source[:80]
