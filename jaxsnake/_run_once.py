"""Programs that run once: compiled without LLVM's optimisations.

Some of jaxsnake's compiled programs run once a call, for microseconds: Güler's
constraint analysis of a singular Lagrangian at a few sample points
(`mechanics.guler_system`: the projections onto each generation's constraint surface, the
brackets there, the Schur complement near the state), the rank of the Hessian (1.78)
(`mechanics.hessian_rank`) and the initial states of a batch (`simulate_batch`). Their
compilation is all they cost, and much of an XLA:CPU compilation is LLVM's optimisation
of the generated code, which such a program never repays. `run_once_jit` compiles them at
`xla_backend_optimization_level=0`.

Measured (2026-12-25, fresh processes without the compilation cache, three alternating
pairs): `guler_system` of the thesis's `SnakeboardMu` and of `DiskMu` took 17.5–23.9 s
together against 26.3–28.0 s, XLA's share of the process 11.7–16.7 s against 20.0–21.0 s.
The batch's initial states (`simulate_batch`'s `_prepare`): 0.53–0.57 s against 0.61–0.89 s
of the batch benchmark's first call (64 thesis conditions; its run 0.15–0.19 ms either way).
The values are the optimised program's to round-off (LLVM may order a sum or contract a
multiply-add differently): every array of both analyses equal or within 1.8e-15. A
program that runs many times (a solve's loop, an optimiser's step) keeps XLA's default:
without the optimisations a first `simulate` ran twice as long (8 → 15–18 ms).
"""

import jax

COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}
"""XLA's options of `run_once_jit`."""


def run_once_jit(fn, **kwargs):
    """`jax.jit(fn, **kwargs)` compiled with `COMPILER_OPTIONS`: for a program that runs
    once a call, whose compilation is all it costs. Inside another trace it is inlined
    and compiled with its caller's options."""
    return jax.jit(fn, compiler_options=COMPILER_OPTIONS, **kwargs)
