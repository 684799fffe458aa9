"""What the benchmark scripts share: timing, the rows they report and how they print them.

A script prints its rows either as one JSON line (`--json`, read by `jaxsnake bench`,
which formats the table of all benchmarks) or, run by hand, one line per figure. This
module is the benchmarks' own; they import nothing of `jaxsnake.cli`.
"""

import json
import time

import jax


def timed(fn):
    """`(fn(), seconds)`, waiting for JAX's asynchronous results."""
    start = time.perf_counter()
    out = fn()
    jax.block_until_ready(out)
    return out, time.perf_counter() - start


def best_of(fn, repeats: int = 3):
    """`(fn(), least seconds)` over `repeats` timed calls: on a shared machine one call
    can take twice as long as the next, and the least is the cost of the work."""
    runs = [timed(fn) for _ in range(repeats)]
    return runs[-1][0], min(seconds for _, seconds in runs)


def ratio(row: dict) -> float | None:
    """How far ahead of its reference a row is (above 1: ahead)."""
    value, ref = row.get("value"), row.get("reference")
    if value is None or not ref:
        return None
    return value / ref if row.get("better", "higher") == "higher" else (ref / value if value else None)


def report(name: str, rows: list[dict], as_json: bool) -> None:
    """Print `rows` as one JSON line, or one readable line per figure."""
    if as_json:
        print(json.dumps(rows))
        return
    print(f"== {name}")
    for row in rows:
        if "note" in row:
            print(f"   note: {row['note']}")
            continue
        if "value" not in row:
            print(f"   {json.dumps(row.get('info', row))}")
            continue
        r = ratio(row)
        against = (
            ""
            if row.get("reference") is None
            else f" vs {row['reference']:.4g} ({row.get('reference_name', '')})"
        )
        print(
            f"{row['figure']}: {row['value']:.4g} {row.get('unit', '')}{against}"
            + (f", {r:.2f}x" if r else "")
        )
