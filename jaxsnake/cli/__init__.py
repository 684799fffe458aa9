"""The `jaxsnake` command line: `jaxsnake COMMAND --help` for each command.

Each command lives in its own module with `add_parser(subparsers)` and `run(args)`; the
commands that write files share `_output.OutputDir` (checked `--out`, `--force`, staged
files, `manifest.json`). One exit-status table for every command:

    0    success
    1    a run stopped early (singular configuration, step limit); its outputs are written
    2    bad usage: a bad option or value, or an `--out` that cannot be used
    3    an I/O failure while writing the outputs
    70   an internal error (a bug in jaxsnake): the traceback is printed, nothing is written
    130  interrupted (SIGINT / Ctrl-C); the output folder is left as it was

Every error but an internal one is one line on stderr, `jaxsnake: error: ...`. (Python's
own status for an uncaught exception is 1, which would read as "stopped early".)
"""

import argparse
import importlib
import os
import sys
import traceback

from ._output import check_folder as check_folder

# Command modules, in the order `jaxsnake --help` lists them.
COMMANDS = ("thesis", "simulate", "optimize", "bench", "constraints")
"""The command modules (`jaxsnake/cli/_NAME.py`), in the order `jaxsnake --help` lists them."""

EXIT_SUCCESS = 0
"""Exit status: the command did what it was asked."""
EXIT_STOPPED_EARLY = 1
"""Exit status: a run stopped early (a singularity, the step limit); its outputs up to the
stop are written and `manifest.json` says `stopped_early`."""
EXIT_USAGE = 2
"""Exit status: bad usage (an option, `--init`, an unusable `--out`), one line on stderr."""
EXIT_IO = 3
"""Exit status: an I/O failure while writing; the previous outputs are kept."""
EXIT_INTERNAL = 70  # EX_SOFTWARE of sysexits.h
"""Exit status: an internal error (a bug), with its traceback."""
EXIT_INTERRUPTED = 130
"""Exit status: interrupted (SIGINT); the folder holds the complete previous or new state."""


class UsageError(Exception):
    """A bad option value: one line on stderr, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The `jaxsnake` argument parser with one subcommand per module of `COMMANDS` (a bad
    option raises `UsageError` instead of exiting)."""
    parser = _Parser(prog="jaxsnake", description="Differentiable snakeboard mechanics in JAX.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"jaxsnake.cli._{name}").add_parser(sub)
    return parser


def _one_line(prefix: str, err: BaseException) -> str:
    text = str(err).strip()
    first = text.splitlines()[0] if text else type(err).__name__
    return f"jaxsnake: {prefix}{first}"


def _enable_cache() -> None:
    """Every command reuses compiled solves across runs (`JAXSNAKE_CACHE_DIR=off`: never)."""
    from .._cache import enable_compilation_cache

    enable_compilation_cache()


def main(argv=None) -> int:
    """Run one command; returns its exit status (the table above).

    Called as a program (`argv` None), an interrupt ends the process at once with status
    130 (`os._exit`), without the interpreter's teardown, which can crash while XLA's
    compiler threads are still running."""
    as_program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        args.argv = ["jaxsnake", *argv]
        if as_program:  # a real command line; `main([...])` from Python leaves JAX's config alone
            _enable_cache()
        return int(args.run(args) or 0)
    except (UsageError, ValueError) as err:
        print(_one_line("error: ", err), file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:
        name = f" {err.filename}" if getattr(err, "filename", None) else ""
        reason = err.strerror or str(err) or type(err).__name__
        print(f"jaxsnake: error: I/O failure{name}: {reason}".splitlines()[0], file=sys.stderr)
        return EXIT_IO
    except Exception:
        traceback.print_exc()
        print("jaxsnake: internal error (a bug; please report it with the traceback above)", file=sys.stderr)
        return EXIT_INTERNAL
    except KeyboardInterrupt as err:
        print(_one_line("interrupted: ", err) if str(err) else "jaxsnake: interrupted", file=sys.stderr)
        if as_program:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(EXIT_INTERRUPTED)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
