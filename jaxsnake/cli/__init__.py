"""The `jaxsnake` command line: `jaxsnake COMMAND --help` for each command.

Each command lives in its own module with `add_parser(subparsers)` and `run(args)`.
Errors print one line and exit with status 2.
"""

import argparse
import importlib
import sys

# Command modules, in the order `jaxsnake --help` lists them.
COMMANDS = ("thesis", "simulate", "optimize", "bench", "constraints")


class UsageError(Exception):
    """A bad option value: one line on stderr, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxsnake", description="Differentiable snakeboard mechanics in JAX.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"jaxsnake.cli._{name}").add_parser(sub)
    return parser


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.run(args) or 0)
    except (UsageError, ValueError) as err:
        print(f"jaxsnake: error: {err}".splitlines()[0], file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
