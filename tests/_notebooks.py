"""Executing the notebooks in tests: each notebook prints one `NOTEBOOK_RESULTS {json}`
line with the numbers it computed, which its test reads back and checks."""

import json
import os
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def execute_notebook(name: str, cwd: Path):
    """The executed notebook `notebooks/<name>` (run in `cwd`); fails on any error output."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    os.environ.setdefault("MPLBACKEND", "Agg")
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
    ).execute()
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, errors
    return nb


def notebook_results(nb) -> dict:
    """The dict the notebook printed after `NOTEBOOK_RESULTS `."""
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            text = out.get("text", "")
            if out.get("output_type") == "stream" and "NOTEBOOK_RESULTS " in text:
                return json.loads(text.split("NOTEBOOK_RESULTS ", 1)[1])
    raise AssertionError("the notebook printed no NOTEBOOK_RESULTS line")


def saved_without_outputs(name: str) -> bool:
    """The repository convention: notebooks are committed without outputs."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    return all(
        not c.get("outputs") and c.get("execution_count") is None for c in nb.cells if c.cell_type == "code"
    )
