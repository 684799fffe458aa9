"""MkDocs hooks for jaxsnake's site; everything generated comes from the package itself.

- Examples: every notebook `notebooks/NAME.ipynb` is a page `examples/NAME.ipynb`, its
  executed copy with the outputs stored (written by `docs/_hooks/render_examples.py`,
  rendered by mkdocs-jupyter, never executed at build time); this adds each to the
  "Examples" section of the nav, in name order, so a new notebook needs no edit here.
- `<!-- jaxsnake:top-level -->` (api/index.md): the names `jaxsnake/__init__.py`
  re-exports, each linked to its entry on its layer's page, taken from the package; a
  name that comes from no layer (defined by `jaxsnake` itself) is documented there.
- `<!-- jaxsnake:cli -->` (cli.md): `jaxsnake --help` and `jaxsnake COMMAND --help` for
  each command of `jaxsnake.cli.COMMANDS`, from the argparse parsers.
"""

import io
import os
import types
from contextlib import redirect_stdout
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"

# The layers whose pages document the re-exports, in the order `jaxsnake/__init__.py`
# and the API pages list them.
LAYERS = ("mechanics", "systems", "inputs", "simulation", "optimize", "analysis")


def _notebooks():
    return sorted(NOTEBOOKS.glob("*.ipynb"))


def _title(path: Path) -> str:
    return path.stem.split("_", 1)[-1].replace("_", " ").capitalize()


def on_config(config, **kwargs):
    for entry in config["nav"]:
        if isinstance(entry, dict) and "Examples" in entry:
            entry["Examples"] = [{_title(p): f"examples/{p.name}"} for p in _notebooks()]
    return config


def top_level_table() -> str:
    """A table of `jaxsnake`'s public names: the layer each comes from and a link to it;
    then the names `jaxsnake` defines itself (none of a layer), documented here."""
    import jaxsnake

    rows, own = [], []
    for name in sorted(n for n in vars(jaxsnake) if not n.startswith("_")):
        obj = getattr(jaxsnake, name)
        if isinstance(obj, types.ModuleType):
            page = obj.__name__.split(".")[1]
            page = page if page in LAYERS else "front-ends"
            rows.append(f"| `jaxsnake.{name}` | module | [`{obj.__name__}`]({page}.md) |")
            continue
        layer = next(
            (layer for layer in LAYERS if getattr(getattr(jaxsnake, layer), name, None) is obj), None
        )
        if layer is None:
            own.append(name)
            rows.append(f"| `jaxsnake.{name}` | `jaxsnake` | [`jaxsnake.{name}`][jaxsnake.{name}] |")
        else:
            rows.append(
                f"| `jaxsnake.{name}` | {layer} | [`jaxsnake.{layer}.{name}`][jaxsnake.{layer}.{name}] |"
            )
    table = "| name | layer | documented at |\n|---|---|---|\n" + "\n".join(rows)
    if not own:
        return table
    members = "".join(f"\n        - {name}" for name in own)
    return (
        f"{table}\n\n## Defined in `jaxsnake` itself\n\n"
        f"::: jaxsnake\n    options:\n      show_root_toc_entry: false\n      members:{members}\n"
    )


def cli_help() -> str:
    """`--help` of the `jaxsnake` command and of each of its commands, as Markdown."""
    from jaxsnake import cli

    os.environ.setdefault("COLUMNS", "100")
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    parts = [f"### `jaxsnake`\n\n```text\n{parser.format_help()}```\n"]
    for name in cli.COMMANDS:
        buf = io.StringIO()
        with redirect_stdout(buf):
            sub.choices[name].print_help()
        parts.append(f"### `jaxsnake {name}`\n\n```text\n{buf.getvalue()}```\n")
    return "\n".join(parts)


def on_page_markdown(markdown, page, config, files, **kwargs):
    if "<!-- jaxsnake:top-level -->" in markdown:
        markdown = markdown.replace("<!-- jaxsnake:top-level -->", top_level_table())
    if "<!-- jaxsnake:cli -->" in markdown:
        markdown = markdown.replace("<!-- jaxsnake:cli -->", cli_help())
    return markdown
