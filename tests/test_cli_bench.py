"""`jaxsnake bench`: discovery of benchmarks/bench_*.py, the ratio column, errors."""

import textwrap

import pytest

from jaxsnake.cli import main
from jaxsnake.cli._bench import default_dir, discover, ratio

FAKE = textwrap.dedent(
    """
    import json, sys
    rows = [
        {"figure": "throughput", "value": 300.0, "unit": "traj/s", "reference": 6.0,
         "reference_name": "loop", "better": "higher"},
        {"figure": "latency", "value": 0.5, "unit": "s", "reference": 2.0, "reference_name": "loop",
         "better": "lower"},
        {"figure": "memory", "value": 12.0, "unit": "MB", "reference": None},
    ]
    if "--quick" in sys.argv:
        rows[0]["value"] = 30.0
    print("some log line")
    print(json.dumps(rows))
    """
)


def test_ratio_is_above_one_when_ahead_of_the_reference():
    """Oracle: hand-computed ratios (300/6 = 50 for higher-is-better, 2/0.5 = 4 for
    lower-is-better, none without a reference)."""
    assert ratio({"value": 300.0, "reference": 6.0, "better": "higher"}) == pytest.approx(50.0)
    assert ratio({"value": 0.5, "reference": 2.0, "better": "lower"}) == pytest.approx(4.0)
    assert ratio({"value": 1.0, "reference": None}) is None


def test_bench_runs_a_benchmark_script_and_prints_ratios(tmp_path, capsys):
    """Oracle: the fake benchmark's own numbers — the printed table carries 300 vs 6
    as 50.0x and 0.5 s vs 2 s as 4.0x; --quick reaches the script (30 → 5.0x)."""
    (tmp_path / "bench_fake.py").write_text(FAKE)
    assert main(["bench", "--dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "== fake" in out
    assert "50.0x" in out and "4.0x" in out
    assert main(["bench", "fake", "--quick", "--dir", str(tmp_path)]) == 0
    assert "5.0x" in capsys.readouterr().out
    assert main(["bench", "--list", "--dir", str(tmp_path)]) == 0
    assert "fake" in capsys.readouterr().out


def test_bench_errors_are_one_line_and_exit_2(tmp_path, capsys):
    """Oracle: the CLI convention (ValueError → one line on stderr, exit status 2)."""
    assert main(["bench", "--dir", str(tmp_path / "missing")]) == 2
    assert "no benchmarks folder" in capsys.readouterr().err
    (tmp_path / "bench_fake.py").write_text(FAKE)
    assert main(["bench", "nosuch", "--dir", str(tmp_path)]) == 2
    assert "unknown benchmark 'nosuch'" in capsys.readouterr().err


def test_the_repository_ships_the_batch_benchmark():
    """Oracle: the file layout (benchmarks/bench_batch.py is found by discovery)."""
    assert "batch" in discover(default_dir())


def test_a_script_without_json_rows_is_shown_as_it_prints(tmp_path, capsys):
    """Oracle: the script's own text comes through unchanged."""
    (tmp_path / "bench_plain.py").write_text("print('forward 1.0 ms, gradient 3.0 ms: ratio 3.00x')\n")
    assert main(["bench", "plain", "--dir", str(tmp_path)]) == 0
    assert "ratio 3.00x" in capsys.readouterr().out
