"""Render the notebooks for the documentation site: `docs/examples/NAME.ipynb` is
`notebooks/NAME.ipynb` executed, with its outputs (figures, printed numbers) stored.

The site renders these copies and never executes anything at build time; `notebooks/`
keeps the sources, committed without outputs, except 04 (its run takes minutes), which is
committed executed and copied as it is.
`tests/test_docs.py` checks that each copy has exactly its notebook's cells and that
every code cell of it ran without an error, so a notebook edited without rendering again
fails the suite. Rerun after editing a notebook:

    python docs/_hooks/render_examples.py            # all notebooks (a few minutes)
    python docs/_hooks/render_examples.py 02_gaits   # the notebooks whose name starts so

The persistent compilation cache is on (as in the notebooks themselves).
"""

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
EXAMPLES = ROOT / "docs" / "examples"


def render(source: Path, target: Path, timeout: int = 1200) -> None:
    """Execute `source` in a fresh kernel (working directory: a temporary folder) and write
    it, outputs included, to `target`. Raises on a cell that fails."""
    import tempfile

    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(source, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    if code and all(c.get("execution_count") is not None for c in code):
        nbformat.write(nb, target)  # committed with its outputs (04): those are the render
        return
    with tempfile.TemporaryDirectory() as work:
        NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": work}}
        ).execute()
    for cell in nb.cells:  # run times and kernel ids would make every render a diff
        cell.metadata.pop("execution", None)
    nb.metadata.pop("widgets", None)
    target.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, target)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("prefix", nargs="*", help="render only the notebooks whose name starts so")
    args = parser.parse_args(argv)
    # the kernel's inline backend stores each figure as an image output (Agg would not)
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    sources = sorted(NOTEBOOKS.glob("*.ipynb"))
    if args.prefix:
        sources = [p for p in sources if any(p.name.startswith(x) for x in args.prefix)]
        if not sources:
            parser.error(f"no notebook starts with {' or '.join(args.prefix)}")
    for source in sources:
        start = time.perf_counter()
        render(source, EXAMPLES / source.name)
        print(f"{source.name}: {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
