"""`benchmarks/bench_compile.py`'s split of a first call into JAX's compile phases."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import bench_compile  # noqa: E402

sys.path.remove(str(BENCHMARKS))


@pytest.mark.parametrize(
    "spans, length",
    [
        ([], 0.0),
        ([(0.0, 2.0), (1.0, 3.0), (5.0, 6.0)], 4.0),  # overlapping, then apart
        ([(0.0, 10.0), (2.0, 3.0), (4.0, 9.0)], 10.0),  # nested
        ([(1.0, 2.0), (0.0, 1.0)], 2.0),  # touching, unsorted
    ],
)
def test_covered_is_the_length_of_the_union(spans, length):
    """Oracle: the union's length worked out by hand."""
    assert bench_compile.covered(spans) == pytest.approx(length, abs=1e-15)


def test_the_phases_are_jax_s_own_durations():
    """A first call of a `jit` that calls another `jit`. Oracle: the durations JAX reports
    for the same events (its duration listener, a second record of them): each phase is
    their sum (JAX records a trace at the top level only, so the spans do not overlap), the
    phases lie within the call's wall time, and the call's value is the closed form."""
    durations = {phase: [] for phase in bench_compile.PHASES}

    def listener(event, seconds, **kwargs):
        if event in bench_compile.PHASE_EVENTS:
            durations[bench_compile.PHASE_EVENTS[event]].append(seconds)

    inner = jax.jit(lambda x: jnp.sin(x) * 3.0)
    outer = jax.jit(lambda x: inner(x) + jnp.cos(inner(2.0 * x)))
    x = jnp.arange(5.0)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        out, first, phases = bench_compile.phases_of(lambda: outer(x))
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert jnp.allclose(out, jnp.sin(x) * 3.0 + jnp.cos(jnp.sin(2.0 * x) * 3.0), rtol=1e-15)
    for phase in bench_compile.PHASES:
        assert len(durations[phase]) >= 1
        assert phases[phase] == pytest.approx(sum(durations[phase]), rel=1e-6, abs=1e-6)
    assert 0 < sum(phases.values()) <= first


def test_each_case_is_read_against_the_reference_started_just_before_it(monkeypatch):
    """`run`'s pairing and medians, with `_measure` replaced by a machine whose speed
    drifts: every process takes its case's work times a factor that grows by 10% a
    process. Oracle: the ratios worked out by hand. Each case's cold process follows a
    reference process, so its ratio is its work over the bare solve's times 1.1 (one
    process later), whatever the drift before it; the medians are over three rounds."""
    work = {"bare": 1.0, "lagrangian": 2.0, "gradient": 6.0, "bare_gradient": 3.0}
    calls = []

    def measure(case, cache, out, timeout):
        seconds = work[case] * 1.1 ** len(calls)
        calls.append(case)
        return seconds, {phase: seconds / 3 for phase in bench_compile.PHASES}

    monkeypatch.setattr(bench_compile, "_measure", measure)
    rows = bench_compile.run(cases=["lagrangian", "gradient", "bare_gradient"], rounds=3)
    info = rows[-1]["info"]
    # per round: bare cold + warm, then (bare, case cold, case warm) for each case
    assert len(calls) == 3 * (2 + 3 * 3)
    assert info["cold_over_bare"]["lagrangian"] == pytest.approx(round(2.0 * 1.1, 2), abs=1e-12)
    assert info["cold_over_bare"]["gradient"] == pytest.approx(round(6.0 * 1.1, 2), abs=1e-12)
    assert info["cold_over_bare_runs"]["gradient"] == [pytest.approx(6.6, abs=1e-12)] * 3
    for p in bench_compile.PHASES:
        assert info["cold_phases_over_bare"]["lagrangian"][p] == pytest.approx(2.2, abs=1e-12)
    # the gradient over diffrax's own gradient: 6 / 3 times the drift of the 3 processes between
    assert info["gradient_over_bare_gradient"] == pytest.approx(round(2.0 / 1.1**3, 2), abs=1e-12)
    # the table's row gives the median ratio as value / reference
    name = bench_compile.CASES["lagrangian"][0]
    cold_row = next(r for r in rows if r["figure"] == f"{name}: cold")
    assert cold_row["value"] / cold_row["reference"] == pytest.approx(2.2, rel=1e-12)
    with pytest.raises(ValueError, match="rounds must be at least 1"):
        bench_compile.run(cases=["lagrangian"], rounds=0)
