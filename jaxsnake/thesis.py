"""The thesis's Chapter 2 example, reproduced in both of its formulations.

The thesis integrates the extended snakeboard L₁ (2.8) with the parameters and conserved
momenta (2.25) — m = 3 kg, r = ½ m, J₀ = J₁ = 1 kg·m², c₁ = c₂ = c₄ = c₆ = c₇ = 1 — on
t ∈ [0, 10] s, once by the Euler–Lagrange equations (2.10) (Figures 2.2–2.8) and once by
Hamilton's equations (2.29) (Figures 2.9–2.17). It does not state the initial θ, φ, θ̇, φ̇;
the reproduction takes x = y = θ = ψ = λ₁ = λ₂ = 0, φ = 0.2 rad, θ̇ = φ̇ = 0 at t = 0, for
which x, y come out nearly linear and the angles nearly periodic, as the thesis's conclusion
describes. The remaining velocities ẋ, ẏ, ψ̇, λ̇₁, λ̇₂ follow from the c's by (2.31)–(2.35).

This module is in the top layer (with plotting and the CLI); nothing depends on it.
"""

import csv
import io
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._files import atomic_write_text
from ._programs import cached_program
from .simulation import Trajectory, simulate
from .systems import SnakeboardParams, initial_state_from_momenta

LAGRANGIAN_COLUMNS = ("t", "x", "y", "theta", "psi", "phi", "lambda1", "lambda2")
"""Columns of `thesis_lagrangian.csv`: time [s] and the seven coordinates (2.9)."""

HAMILTONIAN_COLUMNS = LAGRANGIAN_COLUMNS + ("p3", "p5")
"""Columns of `thesis_hamiltonian.csv`: as the Lagrangian file plus p₃ (2.36), p₅ (2.37)."""

DEFAULT_INITIAL = dict(
    x=0.0, y=0.0, theta=0.0, psi=0.0, phi=0.2, lambda1=0.0, lambda2=0.0, thetadot=0.0, phidot=0.0
)
"""The reproduction's initial values at t = 0 (the thesis does not state them)."""

DEFAULT_MOMENTA = dict(c1=1.0, c2=1.0, c4=1.0, c6=1.0, c7=1.0)
"""The conserved momenta of (2.25): p₁, p₂, p₄, p₆, p₇ (2.30)."""


class ThesisReproduction(eqx.Module):
    """Both formulations of the thesis example on the same output times.

    - `lagrangian`: state (q, q̇), Euler–Lagrange equations of L₁ (2.10);
    - `hamiltonian`: state (q, p), Hamilton's equations (2.29);
    - `params`, `momenta` (c₁, c₂, c₄, c₆, c₇), `initial` (θ, φ, θ̇, φ̇, x, y, ψ, λ₁, λ₂).
    """

    lagrangian: Trajectory
    hamiltonian: Trajectory
    params: SnakeboardParams
    momenta: dict
    initial: dict

    def summary(self) -> dict:
        """Host-side numbers that check the reproduction:

        - `max_difference`: max over times and coordinates of |q_Lagrange − q_Hamilton|;
        - `energy_drift_lagrangian`, `energy_drift_hamiltonian`: max |H(t) − H(0)| (2.28);
        - `momentum_drift`: max |pᵢ(t) − cᵢ| over p₁, p₂, p₄, p₆, p₇ and both formulations;
        - `G1`, `G2`: the constraint values (2.2)–(2.3) at t = 0 and their largest
          deviation from c₆, c₇ along either trajectory (`G_drift`);
        - `status_lagrangian`, `status_hamiltonian`, `t_stop_lagrangian`, `t_stop_hamiltonian`.
        """
        lag, ham = self.lagrangian, self.hamiltonian
        (E_lag, G_lag, cyc_lag), (E_ham, G_ham, cyc_ham) = _diagnostics(lag, ham)
        valid = np.asarray(lag.valid) & np.asarray(ham.valid)
        diff = np.abs(np.asarray(lag.q) - np.asarray(ham.q))[valid]
        c = np.array([self.momenta[k] for k in ("c1", "c2", "c4", "c6", "c7")], dtype=float)

        def drift(values):
            values = np.asarray(values)[np.asarray(valid)]
            return float(np.max(np.abs(values - values[0]))) if values.size else float("nan")

        G = [np.asarray(g)[valid] for g in (G_lag, G_ham)]
        cyc = [np.asarray(p)[valid] for p in (cyc_lag, cyc_ham)]
        target = c[3:]
        return dict(
            max_difference=float(diff.max()) if diff.size else float("nan"),
            energy_lagrangian=float(np.asarray(E_lag)[0]),
            energy_drift_lagrangian=drift(E_lag),
            energy_drift_hamiltonian=drift(E_ham),
            momentum_drift=float(max(np.max(np.abs(p - c)) for p in cyc)),
            G1=float(G[0][0, 0]),
            G2=float(G[0][0, 1]),
            G_drift=float(max(np.max(np.abs(g - target)) for g in G)),
            status_lagrangian=lag.status_name,
            status_hamiltonian=ham.status_name,
            t_stop_lagrangian=float(lag.t_stop),
            t_stop_hamiltonian=float(ham.t_stop),
            num_points=int(np.asarray(lag.ts).shape[0]),
        )


@cached_program  # a warm `jaxsnake thesis` skips its trace too
@eqx.filter_jit
def _diagnostics(*trajectories):
    """(energy, constraint values, cyclic momenta) of each trajectory, in one compiled
    function (eagerly, their autodiff compiles some fifty one-operation kernels)."""
    return [(t.energy(), t.constraint_values(), t.cyclic_momenta()) for t in trajectories]


def reproduce_thesis(
    params: SnakeboardParams | None = None,
    *,
    t1: float = 10.0,
    num_points: int = 501,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    **values,
) -> ThesisReproduction:
    """Integrate the thesis example in both formulations on [0, t1].

    **Arguments:**
    - `params`: `SnakeboardParams`; default `SnakeboardParams.thesis()` (2.25).
    - `t1`: final time [s]; outputs at `num_points` equally spaced times in [0, t1]
      (default 501: t = 0, 0.02, …, 10).
    - `rtol`, `atol`: tolerances of the step-size controller (`PredictiveController`, Tsit5).
    - keyword values: the conserved momenta `c1, c2, c4, c6, c7` (default 1, (2.25)) and the
      initial values `theta, phi, thetadot, phidot, x, y, psi, lambda1, lambda2`
      [m, rad, rad/s, kg·m] (defaults `DEFAULT_INITIAL`).

    **Returns:** a `ThesisReproduction`.

    **Raises:** `ValueError` for an unknown keyword, `num_points` < 2, or anything that
    `initial_state_from_momenta` or `simulate` rejects (e.g. sin 2φ₀ = 0, where (2.31)–(2.35)
    do not determine the velocities, t1 ≤ 0, non-positive tolerances).
    """
    allowed = set(DEFAULT_INITIAL) | set(DEFAULT_MOMENTA)
    unknown = sorted(set(values) - allowed)
    if unknown:
        raise ValueError(f"unknown initial value(s) {unknown}; allowed are {sorted(allowed)}")
    if int(num_points) < 2:
        raise ValueError(f"num_points must be at least 2, got {num_points}")
    params = SnakeboardParams.thesis() if params is None else params
    momenta = {k: float(values.get(k, v)) for k, v in DEFAULT_MOMENTA.items()}
    initial = {k: float(values.get(k, v)) for k, v in DEFAULT_INITIAL.items()}
    q0, qdot0, p0 = initial_state_from_momenta(params, **momenta, **initial)
    if not float(t1) > 0:
        raise ValueError(f"t1 must be positive, got {t1}")
    ts = jnp.linspace(0.0, float(t1), int(num_points))
    common = dict(t1=float(t1), ts=ts, rtol=rtol, atol=atol, model="extended")
    lag = simulate(params, q0, qdot0, formulation="lagrangian", **common)
    ham = simulate(params, q0, p0=p0, formulation="hamiltonian", **common)
    return ThesisReproduction(lag, ham, params, momenta, initial)


def _write(path: Path, columns, rows) -> Path:
    # Atomic (temporary file + rename): an interrupted write never leaves half a CSV.
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in rows:
        writer.writerow([repr(float(v)) for v in row])
    return atomic_write_text(path, buffer.getvalue())


def write_thesis_csv(repro: ThesisReproduction, out_dir) -> tuple[Path, Path]:
    """Write `thesis_lagrangian.csv` (`LAGRANGIAN_COLUMNS`) and `thesis_hamiltonian.csv`
    (`HAMILTONIAN_COLUMNS`) into `out_dir` (created if missing), one row per output time,
    full float64 precision. Rows after a stop hold NaN. Each file is written atomically
    (temporary file, then renamed into place). Returns the two paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lag, ham = repro.lagrangian, repro.hamiltonian
    lag_rows = np.column_stack([np.asarray(lag.ts), np.asarray(lag.q)])
    ham_rows = np.column_stack([np.asarray(ham.ts), np.asarray(ham.q), np.asarray(ham.p)[:, [2, 4]]])
    return (
        _write(out / "thesis_lagrangian.csv", LAGRANGIAN_COLUMNS, lag_rows),
        _write(out / "thesis_hamiltonian.csv", HAMILTONIAN_COLUMNS, ham_rows),
    )
