"""The persistent compilation cache (`jaxsnake.enable_compilation_cache`, `JAXSNAKE_CACHE_DIR`).

Each run is a fresh subprocess (JAX decides once per process whether it uses a cache) on a
tiny problem: the Heisenberg system, extended model, Tsit5 at 1e-8 on [0, 1]. Beside JAX's
executables the cache keeps the traced programs (`jaxsnake._programs`, in `programs/`).
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import jaxsnake
from jaxsnake import _cache

ROOT = Path(__file__).resolve().parents[1]

# Integrates a tiny problem and saves its outputs (bit patterns) to argv[1].
RUN = textwrap.dedent(
    """
    import sys
    from jax import monitoring
    traced = set()  # the functions JAX traces in this process
    # the programs XLA compiles: JAX's compile event also times each load from the cache
    events = dict(compile=0, hit=0)
    def listen(event, _, **kw):
        if event.endswith("jaxpr_trace_duration"):
            traced.add(kw.get("fun_name"))
        if event.endswith("backend_compile_duration"):
            events["compile"] += 1
    def count(event, **kw):
        if event == "/jax/compilation_cache/cache_hits":
            events["hit"] += 1
    monitoring.register_event_duration_secs_listener(listen)
    monitoring.register_event_listener(count)
    import jax.numpy as jnp
    import numpy as np
    import jaxsnake as js

    if len(sys.argv) > 2:
        print("ENABLED", js.enable_compilation_cache(sys.argv[2]))
    traj = js.simulate(js.Heisenberg(), jnp.array([0.1, 0.2, 0.0]), jnp.array([0.3, -0.2, 0.0]),
                       t1=1.0, rtol=1e-8, atol=1e-8)
    np.savez(sys.argv[1], q=np.asarray(traj.q), qdot=np.asarray(traj.qdot), p=np.asarray(traj.p),
             t_stop=np.asarray(traj.t_stop), num_steps=np.asarray(traj.num_steps))
    print("TRACED", sorted(map(str, traced)))
    print("COMPILED", events["compile"] - events["hit"])
    """
)


def _env(tmp_path, cache=None, **extra):
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXSNAKE_CACHE"))
    }
    env.update(
        PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
        HOME=str(tmp_path / "home"),
        XDG_CACHE_HOME=str(tmp_path / "xdg"),
        JAX_PLATFORMS="cpu",
        **extra,
    )
    if cache is not None:
        env["JAXSNAKE_CACHE_DIR"] = str(cache)
    return env


def _run(tmp_path, out, *args, **env):
    proc = subprocess.run(
        [sys.executable, "-c", RUN, str(out), *map(str, args)],
        env=_env(tmp_path, **env),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


def _entries(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.glob("*-cache")} if folder.is_dir() else {}


def _load(path):
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


def _assert_bitwise_equal(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


def _programs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (folder / "programs").glob("*.program")}


def _traced(proc) -> str:
    return next(line for line in proc.stdout.splitlines() if line.startswith("TRACED"))


def _compiled(proc) -> int:
    """How many programs XLA compiled in the run: JAX's compile events less its cache hits
    (JAX times each load from the cache as a compile event too)."""
    return int(next(line for line in proc.stdout.splitlines() if line.startswith("COMPILED")).split()[1])


EXPORT = "export_solve_initial_value_problem"  # the trace of the solve for its program


def _files_under(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file()] if folder.exists() else []


@pytest.fixture(scope="module")
def uncached(tmp_path_factory):
    """The oracle run: `JAXSNAKE_CACHE_DIR=off`, which also overrides an explicit
    `enable_compilation_cache(path)` in the program."""
    tmp_path = tmp_path_factory.mktemp("uncached")
    explicit = tmp_path / "explicit"
    proc = _run(tmp_path, tmp_path / "off.npz", explicit, cache="off")
    assert "ENABLED None" in proc.stdout
    assert not explicit.exists()
    return _load(tmp_path / "off.npz")


def test_cached_results_equal_uncached_bit_for_bit_and_survive_corrupt_entries(tmp_path, uncached):
    """Oracle: the uncached run. `JAXSNAKE_CACHE_DIR=PATH` switches the cache on at import:
    the cold run writes entries there (and nowhere else), the warm run reads them (and
    writes none), and a run on corrupted entries still succeeds; all give bit-identical
    outputs. The main solve itself (`jit_solve_initial_value_problem`: the initial state and
    the integration, with diffrax's host-callback checks left out where the options were
    checked) is among the entries, and so is its traced program: the warm run does not
    trace the solve at all (JAX's trace events name no export of it). Corrupt entries, of
    both kinds, are misses: compiled and traced again, the same outputs."""
    cache = tmp_path / "cache"
    cold = _run(tmp_path, tmp_path / "cold.npz", cache=cache)
    written = _entries(cache)
    assert written, "the cold run wrote no cache entries"
    assert any(name.startswith("jit_solve_initial_value_problem-") for name in written), sorted(written)
    programs = _programs(cache)
    assert len(programs) == 1, sorted(programs)
    assert EXPORT in _traced(cold)
    assert _files_under(tmp_path / "xdg") == [] and _files_under(tmp_path / "home") == []
    warm = _run(tmp_path, tmp_path / "warm.npz", cache=cache)
    assert EXPORT not in _traced(warm), _traced(warm)
    # every program was loaded, the single operations of eager code included
    assert _compiled(cold) > 0 and _compiled(warm) == 0, (_compiled(cold), _compiled(warm))
    assert _entries(cache).keys() == written.keys() and _programs(cache) == programs
    # corrupt every entry: garbage in some, truncated others
    for i, name in enumerate(sorted(written)):
        data = written[name]
        (cache / name).write_bytes(os.urandom(len(data)) if i % 2 else data[: len(data) // 2])
    ((name, data),) = programs.items()
    (cache / "programs" / name).write_bytes(data[: len(data) // 2])
    proc = _run(tmp_path, tmp_path / "corrupt.npz", cache=cache)
    assert "Error reading persistent compilation cache entry" in proc.stderr
    assert EXPORT in _traced(proc) and _programs(cache) == programs  # traced again, rewritten
    for name in ("cold", "warm", "corrupt"):
        _assert_bitwise_equal(uncached, _load(tmp_path / f"{name}.npz"))


def test_program_cache_off_keeps_no_programs(tmp_path, uncached):
    """Oracle: the uncached run, bit for bit. `JAXSNAKE_PROGRAM_CACHE=off` keeps JAX's
    executables but no traced programs: the solve is traced as without a cache."""
    cache = tmp_path / "cache"
    proc = _run(tmp_path, tmp_path / "off.npz", cache=cache, JAXSNAKE_PROGRAM_CACHE="off")
    assert "export_" not in _traced(proc) and "solve_initial_value_problem" in _traced(proc)
    _assert_bitwise_equal(uncached, _load(tmp_path / "off.npz"))
    assert _entries(cache) and not (cache / "programs").exists()


def test_plain_import_writes_nothing(tmp_path):
    """Oracle: no file appears under HOME, XDG_CACHE_HOME or the working directory, and
    JAX's cache directory stays unset, after an import and an integration."""
    work = tmp_path / "work"
    work.mkdir()
    code = "import jax, jaxsnake, jax.numpy as jnp; " + (
        "jaxsnake.simulate(jaxsnake.Heisenberg(), jnp.array([0.1, 0.2, 0.0]), jnp.array([0.3, -0.2, 0.0]), "
        "t1=0.5, rtol=1e-6, atol=1e-6); print(jax.config.jax_compilation_cache_dir)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env=_env(tmp_path),
        cwd=work,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "None"
    assert _files_under(tmp_path / "home") == [] and _files_under(tmp_path / "xdg") == []
    assert _files_under(work) == []


@pytest.mark.parametrize("value, created", [(None, True), ("off", False)])
def test_cli_switches_the_default_cache_on_unless_off(tmp_path, value, created):
    proc = subprocess.run(
        [sys.executable, "-m", "jaxsnake", "bench", "--list"],
        env=_env(tmp_path, cache=value),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "xdg" / "jaxsnake" / "jax").is_dir() == created


def test_unusable_cache_dir_warns_once_and_runs_uncached(tmp_path, uncached):
    """Oracle: the uncached run's outputs, bit for bit; one warning line on stderr, no
    traceback. (A path that is itself a file: `test_enable_in_process_...`.)"""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    proc = _run(tmp_path, tmp_path / "bad.npz", cache=blocker / "cache")
    warnings = [line for line in proc.stderr.splitlines() if "jaxsnake: warning" in line]
    assert len(warnings) == 1 and "compilation cache off" in warnings[0], proc.stderr
    assert "Traceback" not in proc.stderr
    _assert_bitwise_equal(uncached, _load(tmp_path / "bad.npz"))


def test_enable_in_process_rejects_bad_paths_without_touching_jax(tmp_path, monkeypatch, capfd):
    """In this process only the calls that leave the cache off (the test session stays
    uncached)."""
    import jax

    monkeypatch.delenv("JAXSNAKE_CACHE_DIR", raising=False)
    before = jax.config.jax_compilation_cache_dir
    blocker = tmp_path / "f"
    blocker.write_text("x")
    for bad in (blocker, blocker / "below"):
        assert jaxsnake.enable_compilation_cache(bad) is None
        assert capfd.readouterr().err.count("jaxsnake: warning") == 1
    monkeypatch.setenv("JAXSNAKE_CACHE_DIR", "OFF")
    assert jaxsnake.enable_compilation_cache(tmp_path / "ok") is None
    assert not (tmp_path / "ok").exists()
    assert jax.config.jax_compilation_cache_dir == before


def test_default_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _cache.default_cache_dir() == tmp_path / "jaxsnake" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert _cache.default_cache_dir() == tmp_path / "h" / ".cache" / "jaxsnake" / "jax"


def test_a_cache_set_through_jax_is_kept(tmp_path):
    code = "import jaxsnake; print(jaxsnake.enable_compilation_cache())"
    env = _env(tmp_path, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax-own"))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(tmp_path / "jax-own")
    assert _files_under(tmp_path / "xdg") == []


def _host_callbacks(lowered) -> int:
    return lowered.as_text().count("cpu_callback")


def test_a_solve_under_the_callers_jit_has_no_host_callbacks_when_its_times_are_given():
    """Oracle: the lowered program's text. `simulate` with concrete t1/ts called inside the
    caller's `jax.jit` on a traced torque (as an optimiser's loss is) compiles without
    diffrax's host-callback checks, which keep an executable out of the cache; with traced
    times they stay, even after a solve of the same shapes traced without them (equinox's
    cache of traced checks does not know the mode). The result equals the eager call bit
    for bit, and the time checks still run there: decreasing concrete ts raise at trace
    time."""
    import jax
    import jax.numpy as jnp

    import jaxsnake as js

    disk, state = js.RollingDisk(), jnp.zeros(4)

    def final(tau, t1=1.0, ts=None):
        torque = js.Torque(js.ConstantSignal(jnp.stack([0.0 * tau, tau])))
        return js.simulate(disk, state, state, control=torque, t1=t1, ts=ts, model="nonholonomic").q_final

    ts = jnp.linspace(0.0, 1.0, 5)  # concrete: made outside the trace
    given = jax.jit(lambda tau: final(tau, ts=ts)).lower(0.3)
    final(0.3)  # a solve without the checks, of the same shapes as the next one
    traced = jax.jit(lambda tau, t1: final(tau, t1=t1)).lower(0.3, 1.0)
    assert _host_callbacks(given) == 0
    assert _host_callbacks(traced) > 0
    np.testing.assert_array_equal(given.compile()(0.3), final(0.3, ts=ts))
    with pytest.raises(ValueError, match="strictly increasing"):
        jax.jit(lambda tau: final(tau, ts=np.array([0.0, 0.5, 0.25]))).lower(0.3)


def test_a_gait_problem_taken_by_the_callers_jit_simulates_without_host_callbacks():
    """Oracle: the lowered program's text, and the eager call bit for bit. A `GaitProblem`
    checks its times when it is built; a caller's `eqx.filter_jit` that takes the problem
    as an argument (a lambda of it, or its bound `simulate`) traces them, and its solve
    still leaves diffrax's callback checks out, so that the caller's program can be
    cached. Unordered times still raise, where the problem is built."""
    import equinox as eqx
    import jax.numpy as jnp

    import jaxsnake as js

    def problem(ts):
        return js.GaitProblem(js.RollingDisk(), jnp.zeros(4), jnp.zeros(4), t1=1.0, ts=ts, control="torque")

    p, gait = problem(jnp.linspace(0.0, 1.0, 5)), js.ConstantSignal(jnp.array([0.0, 0.3]))
    final = eqx.filter_jit(lambda p_, g: p_.simulate(g).q_final)
    assert _host_callbacks(final.lower(p, gait)) == 0
    assert _host_callbacks(eqx.filter_jit(p.simulate).lower(gait)) == 0
    np.testing.assert_array_equal(final(p, gait), p.simulate(gait).q_final)
    with pytest.raises(ValueError, match="strictly increasing"):
        problem(jnp.array([0.0, 0.5, 0.25]))


def test_a_gradient_of_a_gait_problem_has_no_host_callbacks():
    """Oracle: the lowered program's text (2 host callbacks until 2026-12-24). The caller's
    `jax.jit(jax.value_and_grad(...))` of `GaitProblem.simulate` differentiates the
    singularity event's stop time by `with_stop_time_derivative`, not by optimistix's
    implicit adjoint, whose lineax solve kept a host-callback check (traced when the
    program is lowered) and with it the gradient out of JAX's cache."""
    import jax
    import jax.numpy as jnp

    import jaxsnake as js

    p = js.GaitProblem(
        js.RollingDisk(), jnp.zeros(4), jnp.zeros(4), t1=1.0, ts=jnp.linspace(0.0, 1.0, 5), control="torque"
    )

    def loss(a):
        return p.simulate(js.ConstantSignal(jnp.array([0.0, a]))).q_final[0]

    assert _host_callbacks(jax.jit(jax.value_and_grad(loss)).lower(0.3)) == 0


def test_a_solve_traced_with_the_checks_off_is_not_reused_where_they_are_needed():
    """Oracle: diffrax's own check that `saveat.ts` increase, which runs inside the solve
    when the times are traced. An optimiser traces its step with equinox's checks off
    (`runtime_checks_off`); a later solve of the same shapes under another caller's jit,
    with traced, unordered times, must still raise, and must keep its host callbacks
    (the jitted solve is keyed on the check mode, not reused from the trace without
    them)."""
    import jax
    import jax.numpy as jnp

    import jaxsnake as js
    from jaxsnake.simulation import runtime_checks_off

    disk, state = js.RollingDisk(), jnp.zeros(4)

    def final(ts):
        return js.simulate(disk, state, state, t1=1.0, ts=ts, model="nonholonomic").q_final

    with runtime_checks_off(True):
        unchecked = jax.jit(lambda ts: final(ts)).lower(jnp.linspace(0.0, 1.0, 3))
    checked = jax.jit(lambda ts: final(ts))
    assert _host_callbacks(unchecked) == 0
    assert _host_callbacks(checked.lower(jnp.linspace(0.0, 1.0, 3))) > 0
    with pytest.raises(Exception, match="saveat.ts must be increasing"):
        jax.block_until_ready(checked(jnp.array([0.0, 1.0, 0.5])))


def _assert_writes_entry(tmp_path, script: str, *prefixes: str, programs: int = 0):
    """Run `script` in a fresh process with an empty cache; for each of `prefixes`, an entry
    whose name starts with it must be among those it writes, and at least `programs` traced
    programs must be kept beside them."""
    cache = tmp_path / "cache"
    env = _env(tmp_path, cache=cache)
    run = [sys.executable, "-c", script]
    proc = subprocess.run(run, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    written = sorted(_entries(cache))
    for prefix in prefixes:
        assert any(name.startswith(prefix) for name in written), (prefix, written)
    assert len(_programs(cache)) >= programs, sorted(_programs(cache))


# Integrates the Landau problem's complete Hamilton–Jacobi system (Güler) once.
RUN_GULER = textwrap.dedent(
    """
    import jax.numpy as jnp
    from jaxsnake import mechanics, systems
    from jaxsnake.simulation import integrate_guler

    s = systems.Landau(B=2.0, k=1.0)
    q, qdot = s.initial_state()
    g = mechanics.guler_system(s.lagrangian, q, qdot)
    integrate_guler(g, q, t1=1.0, ts=jnp.linspace(0.0, 1.0, 5)).q.block_until_ready()
    """
)


def test_the_guler_solve_is_written_to_the_cache(tmp_path):
    """Oracle: the cache folder. JAX writes no entry for an executable with host callbacks;
    `integrate_guler` checks its times on the host and leaves diffrax's callback checks out,
    so its solve (`jit__solve`) is among the entries a first run writes."""
    _assert_writes_entry(tmp_path, RUN_GULER, "jit__solve-", programs=2)  # the solve and the constraint check


# One outer step of optimize_gait_constrained (two inner ProjectedLBFGS iterations of
# optimize_gait on the augmented Lagrangian, reverse-mode gradients through the singularity
# event) on the rolling disk pushed by a constant torque: its costs and residuals are
# evaluated by a compiled forward run before and after the inner run.
RUN_OPTIMIZE = textwrap.dedent(
    """
    import jax.numpy as jnp
    import jaxsnake as js
    from jaxsnake import optimize as opt

    problem = opt.GaitProblem(js.RollingDisk(), jnp.zeros(4), jnp.zeros(4), t1=1.0,
                              ts=jnp.array([0.0, 1.0]), control="torque", linear_solver="lu")
    gait = js.ConstantSignal(jnp.array([0.0, 0.3]))
    opt.optimize_gait_constrained(problem, opt.TorqueEffort(), opt.TargetPose([0.2], names=("x",)), gait,
                                  max_outer=1, max_iters=2, progress=False)
    """
)


def test_an_optimisation_step_is_written_to_the_cache(tmp_path):
    """Oracle: the cache folder. The compiled step of `optimize_gait` (a gradient through the
    singularity event's stop time) and the compiled costs and residuals of the constrained
    method hold no host callbacks where the problem's times were checked on the host, so JAX
    writes them (`jit__round`, `jit__costs_and_residuals`) to the cache, and keeps their
    traced programs (the multistart round, the costs at the start and after the outer step:
    two programs at least). The problem solves with LU, the smaller program to compile in a
    fresh process; the default ("pivoted") gradient's callbacks are counted in
    `test_a_gradient_of_a_gait_problem_has_no_host_callbacks`."""
    _assert_writes_entry(tmp_path, RUN_OPTIMIZE, "jit__round-", "jit__costs_and_residuals-", programs=2)
