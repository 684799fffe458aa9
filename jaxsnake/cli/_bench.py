"""`jaxsnake bench`: run the benchmarks in `benchmarks/` and print each figure next to
its reference, with the ratio.

A benchmark is a script `benchmarks/bench_<name>.py`. Run with `--json` (and
`--quick` for small settings) it prints, as its last line, a JSON list of rows
`{"figure", "value", "unit", "reference", "reference_name", "better"}` (`better` is
"higher" or "lower"; `reference` may be null) and optionally `{"figure": "info",
"info": {...}}` and `{"figure": "note", "note": "..."}` (printed as it is, e.g. that a
reference could not run). A script without a `--json` option is run plainly and its output shown
as it is. Each script runs in its own process, so it can set up its devices (e.g.
XLA_FLAGS) before JAX starts.
"""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "bench",
        help="run the benchmarks and print figures next to their references",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all), e.g. batch")
    parser.add_argument("--quick", action="store_true", help="small settings (a smoke run)")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    parser.add_argument(
        "--dir", type=Path, default=None, help="the benchmarks folder (default: the repository's)"
    )
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per benchmark (default 3600)")
    parser.set_defaults(run=run)
    return parser


def default_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "benchmarks"


def discover(folder: Path) -> dict[str, Path]:
    """{name: path} of the `bench_<name>.py` scripts in `folder`."""
    if not folder.is_dir():
        raise ValueError(f"no benchmarks folder at {folder} (use --dir)")
    return {p.stem.removeprefix("bench_"): p for p in sorted(folder.glob("bench_*.py"))}


def ratio(row: dict) -> float | None:
    """value / reference for higher-is-better figures, reference / value for
    lower-is-better ones: above 1 means ahead of the reference."""
    value, ref = row.get("value"), row.get("reference")
    if value is None or not ref:
        return None
    if row.get("better", "higher") == "higher":
        return value / ref
    return ref / value if value else None


def format_rows(name: str, rows: list[dict]) -> str:
    lines = [
        f"== {name}",
        f"{'figure':58s} {'value':>12s} {'reference':>12s} {'ratio':>9s}  reference is [unit]",
    ]
    for row in rows:
        if "note" in row:
            lines.append(f"   note: {row['note']}")
            continue
        if "value" not in row:
            lines.append("   " + json.dumps(row.get("info", row)))
            continue
        ref = row.get("reference")
        r = ratio(row)
        value_s = "n/a" if row["value"] is None else f"{row['value']:12.4g}"
        ref_s = "" if ref is None else f"{ref:12.4g}"
        ratio_s = "" if r is None else f"{r:8.1f}x"
        lines.append(
            f"{row['figure'][:58]:58s} {value_s:>12s} {ref_s:>12s} {ratio_s:>9s}  "
            f"{row.get('reference_name', '')} [{row.get('unit', '')}]"
        )
    return "\n".join(lines)


def run(args) -> int:
    scripts = discover(args.dir or default_dir())
    if args.list:
        for name, path in scripts.items():
            print(f"{name}\t{path}")
        return 0
    unknown = [n for n in args.names if n not in scripts]
    if unknown:
        raise ValueError(f"unknown benchmark {unknown[0]!r}; available: {', '.join(scripts) or 'none'}")
    if not scripts:
        raise ValueError(f"no bench_*.py scripts in {args.dir or default_dir()}")
    if not (importlib.util.find_spec("numba") and importlib.util.find_spec("CyRK")):
        print("note: numba and CyRK are not installed; the benchmarks skip their CyRK references "
              "(pip install '.[bench]')")  # fmt: skip
    failed = 0
    for name in args.names or list(scripts):
        # Scripts that know `--json` give rows for the table; others print their own report.
        wants_json = "--json" in scripts[name].read_text()
        cmd = [sys.executable, str(scripts[name])] + (["--json"] if wants_json else [])
        cmd += ["--quick"] if args.quick else []
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
        if proc.returncode != 0:
            failed += 1
            tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
            print(f"== {name}: failed (exit {proc.returncode}): {tail[0]}")
            continue
        lines = proc.stdout.strip().splitlines()
        try:
            rows = json.loads(lines[-1])
        except (IndexError, json.JSONDecodeError):
            print(f"== {name}\n{proc.stdout}")
            continue
        print(format_rows(name, rows))
    return 1 if failed else 0
