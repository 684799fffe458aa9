"""The snakeboard's gaits: sinusoidal rotor ψ and wheel angle φ (REFERENCE: "drive",
"rotate", "parallel parking"), tuned on `SnakeboardParams.realistic()` as prescribed
shapes; each docstring gives the motion measured there."""

import jax.numpy as jnp

from ..inputs import SinusoidalGait


def drive_gait(a_psi=1.0, a_phi=0.5, omega=1.0, phase=jnp.pi) -> SinusoidalGait:
    """ψ = a_ψ sin ωt, φ = a_φ sin(ωt + δ) at the same frequency, δ = π by default.

    **Arguments:** `a_psi`, `a_phi` amplitudes [rad] (or [N·m] read as torques);
    `omega` [rad/s]; `phase` δ [rad]. **Returns:** a `SinusoidalGait` on (ψ, φ).

    As a prescribed shape on `SnakeboardParams.realistic()` (nonholonomic model, from
    rest) the board accelerates forward along its heading θ = 0: x grows like t²
    (1.76 m after two periods, 4π s, then 6.35 m after 8π s) while θ oscillates about 0
    and y stays below 0.06 m. δ = 0 drives backwards; δ = ±π/2 hardly moves.
    """
    return SinusoidalGait([a_psi, a_phi], [omega, omega], [0.0, phase])


def rotate_gait(a_psi=1.0, a_phi=0.5, omega=1.0, phase=0.0) -> SinusoidalGait:
    """ψ = a_ψ sin 2ωt, φ = a_φ sin(ωt + δ): the rotor at twice the axle frequency.

    **Arguments:** as for `drive_gait` (δ = 0 by default). **Returns:** a
    `SinusoidalGait` on (ψ, φ).

    On `SnakeboardParams.realistic()` (shape, nonholonomic, from rest) the heading
    turns by +0.505 rad per period 2π/ω while the centre stays within 0.16 m of the
    start (after 4π s: Δθ = 1.01 rad, displacement 0.08 m). δ = π turns the same way
    with the mirrored path.
    """
    return SinusoidalGait([a_psi, a_phi], [2 * omega, omega], [0.0, phase])


def park_gait(a_psi=1.5, a_phi=0.7, omega=1.0, phase=jnp.pi) -> SinusoidalGait:
    """ψ = a_ψ sin(3ωt/2), φ = a_φ sin(ωt + δ): three rotor oscillations per two axle
    oscillations ("parallel parking").

    **Arguments:** as for `drive_gait` (a_ψ = 1.5, a_φ = 0.7 rad, δ = π by default).
    **Returns:** a `SinusoidalGait` on (ψ, φ).

    On `SnakeboardParams.realistic()` (shape, nonholonomic, from rest) each period
    4π/ω moves the board 0.71 m sideways (+y, to its left) with no net change of x or
    of the heading (both return to 0 to 1e-9); x swings by ±0.7 m within the period.
    δ = 0 moves it to the right.
    """
    return SinusoidalGait([a_psi, a_phi], [1.5 * omega, omega], [0.0, phase])
