"""The snakeboard: Lagrangian (2.6), constraint one-forms (2.2)–(2.5), parameters (2.25)."""

import warnings
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..mechanics import (
    RCOND_SINGULAR,
    as_float,
    check_real,
    check_same_shape,
    complete_state,
    is_concrete,
    mass_matrix,
    reciprocal_condition,
)
from ..mechanics import extended_lagrangian as extend
from ._base import AbstractSystem
from ._validate import check_positive, warn_unphysical


class SnakeboardParams(eqx.Module):
    """Physical parameters of the snakeboard (SI units), a PyTree.

    - `m`: mass of the board [kg]; `r`: distance from the centre to each wheel axle [m];
    - `J0`: rotor inertia, `J1`: inertia of each wheel set (J₁ = J₂) [kg·m²];
    - `J`: the board's own inertia [kg·m²], or `None` for the thesis's simplification 3,
      J + J₀ + J₁ + J₂ = m r², i.e. a total rotational inertia I = m r².

    The total inertia about the vertical axis is I = J + J₀ + 2J₁ (`inertia`). The
    kinetic energy is positive definite iff I > J₀; otherwise a `PhysicalityWarning`
    is issued (the values stay usable, as the thesis's own (2.25) needs).

    Each field is a real scalar or, for a batch (`simulate_batch`), a 1-D array; the
    arrays among them share one length.

    **Raises:** `ValueError` naming the field for a missing (`None`, except `J`),
    non-numeric, empty or more than 1-D value, arrays of different lengths, or a
    non-positive or non-finite value.
    """

    m: Float[Array, ""] = eqx.field(converter=as_float)
    r: Float[Array, ""] = eqx.field(converter=as_float)
    J0: Float[Array, ""] = eqx.field(converter=as_float)
    J1: Float[Array, ""] = eqx.field(converter=as_float)
    J: Float[Array, ""] | None = eqx.field(default=None, converter=as_float)

    def __check_init__(self):
        for name in ("m", "r", "J0", "J1", "J"):
            check_real(self, name, optional=name == "J", ndims=(0, 1))
        check_same_shape(self, "m", "r", "J0", "J1", "J", scalars_allowed=True)
        check_positive(self, "m", "r", "J0", "J1", "J")
        if is_concrete(self.m, self.r, self.J0, self.J1, self.J):
            if np.any(np.asarray(self.inertia) <= np.asarray(self.J0)):
                warn_unphysical(
                    f"snakeboard kinetic energy is not positive definite: the total inertia "
                    f"I = {np.asarray(self.inertia)} does not exceed the rotor inertia "
                    f"J0 = {np.asarray(self.J0)} (I·J0 − J0² ≤ 0), so L (2.6) is indefinite "
                    "and no physical board has these values"
                )

    @property
    def inertia(self) -> Float[Array, ""]:
        """I = J + J₀ + 2J₁, or m r² when J is None (the thesis's (2.6))."""
        if self.J is None:
            return self.m * self.r**2
        return self.J + self.J0 + 2 * self.J1

    def to_system(self) -> "Snakeboard":
        """`Snakeboard(self)`: what a simulation given these parameters integrates."""
        return Snakeboard(self)

    @classmethod
    def thesis(cls) -> "SnakeboardParams":
        """The thesis's values (2.25): m = 3 kg, r = 1/2 m, J₀ = J₁ = 1 kg·m², I = m r².

        Not a physical board (m r² = 0.75 < J₀): it warns, and runs.
        """
        return cls(m=3.0, r=0.5, J0=1.0, J1=1.0)

    @classmethod
    def realistic(cls) -> "SnakeboardParams":
        """The set of the gait literature (citing Ostrowski 1996): m = 6 kg, J = 0.06,
        J₀ = 0.167, J₁ = 0.00167 kg·m², r = 0.3 m (board length 0.6 m)."""
        return cls(m=6.0, r=0.3, J0=0.167, J1=0.00167, J=0.06)

    @classmethod
    def gait_study(cls) -> "SnakeboardParams":
        """The board of the optimisation tasks: m = 1, r = 1, J₀ = 0.3, J₁ = 0.05, J = 0.6."""
        return cls(m=1.0, r=1.0, J0=0.3, J1=0.05, J=0.6)


class Snakeboard(AbstractSystem):
    """The snakeboard on q = (x, y, θ, ψ, φ) (thesis §2.1, simplifications 1–2).

    L = ½m(ẋ² + ẏ²) + ½Iθ̇² + J₀θ̇ψ̇ + ½J₀ψ̇² + J₁φ̇²  (2.6, with I = m r² there)

    G₁ = −sin(θ+φ)ẋ + cos(θ+φ)ẏ − r cos φ θ̇ = 0    (2.2)
    G₂ = −sin(θ−φ)ẋ + cos(θ−φ)ẏ + r cos φ θ̇ = 0    (2.3)

    The controls act on the rotor angle ψ and the wheel angle φ (`actuated`); its gaits
    are `drive_gait`, `rotate_gait` and `park_gait`. The constraints lose rank
    at φ = ±π/2, where both reduce to the same equation.

    **Example:** the accessibility rank is full (5) at depth 3 away from φ = ±π/2:

    ```pycon
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> board = js.Snakeboard(js.SnakeboardParams.realistic())
    >>> js.rank_by_depth(board, jnp.array([0.0, 0.0, 0.0, 0.0, 0.3]), 3)
    (3, 4, 5)

    ```
    """

    params: SnakeboardParams = eqx.field(default_factory=SnakeboardParams.thesis)

    def __check_init__(self):
        if not isinstance(self.params, SnakeboardParams):
            raise ValueError(
                f"Snakeboard.params must be a SnakeboardParams, got {type(self.params).__name__}: "
                f"{self.params!r:.60}"
            )

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "psi", "phi")
    actuated: ClassVar[tuple[str, ...]] = ("psi", "phi")
    cyclic_coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "psi")

    def lagrangian(self, q, qdot):
        p = self.params
        xd, yd, thd, psd, phd = qdot
        return (
            0.5 * p.m * (xd**2 + yd**2)
            + 0.5 * p.inertia * thd**2
            + p.J0 * thd * psd
            + 0.5 * p.J0 * psd**2
            + p.J1 * phd**2
        )

    def constraint_forms(self, q):
        theta, phi = q[2], q[4]
        r = self.params.r
        zero = jnp.zeros_like(theta)
        w1 = jnp.stack([-jnp.sin(theta + phi), jnp.cos(theta + phi), -r * jnp.cos(phi), zero, zero])
        w2 = jnp.stack([-jnp.sin(theta - phi), jnp.cos(theta - phi), r * jnp.cos(phi), zero, zero])
        return jnp.stack([w1, w2])

    def constraint_rank_indicator(self, q):
        """cos φ: changes sign where G₁ and G₂ become dependent (φ = ±π/2)."""
        return jnp.cos(q[4])

    def kinematic_fields(self):
        """Vector fields spanning the constraint distribution ker W (for brackets):
        ∂ψ, ∂φ and X₃ = −2r cos²φ (cos θ ∂x + sin θ ∂y) + sin 2φ ∂θ (rolling about
        the wheels' instantaneous centre). X₃ vanishes at φ = ±π/2."""
        r = self.params.r

        def d_psi(q):
            return jnp.zeros_like(q).at[3].set(1.0)

        def d_phi(q):
            return jnp.zeros_like(q).at[4].set(1.0)

        def roll(q):
            theta, phi = q[2], q[4]
            c2 = -2 * r * jnp.cos(phi) ** 2
            zero = jnp.zeros_like(theta)
            return jnp.stack([c2 * jnp.cos(theta), c2 * jnp.sin(theta), jnp.sin(2 * phi), zero, zero])

        return [d_psi, d_phi, roll]


def extended_lagrangian(params: SnakeboardParams | None = None):
    """Deprecated: L₁ (2.8) of the snakeboard, i.e.
    `jaxsnake.mechanics.extended_lagrangian(board.lagrangian, board.constraint_forms, 5)`
    for `board = Snakeboard(params)` (the thesis's board for `None`)."""
    warnings.warn(
        "jaxsnake.extended_lagrangian(params) is deprecated; use jaxsnake.mechanics."
        "extended_lagrangian(board.lagrangian, board.constraint_forms, 5)",
        DeprecationWarning,
        stacklevel=2,
    )
    return _snakeboard_L1(SnakeboardParams.thesis() if params is None else params)


def _snakeboard_L1(params: SnakeboardParams):
    """L₁(q, q̇) of (2.8) on (x, y, θ, ψ, φ, λ₁, λ₂) (2.9): L + λ̇₁G₁ + λ̇₂G₂ (2.7); its mass
    matrix ∂²L₁/∂q̇² is the thesis's aᵢⱼ (2.27)."""
    board = Snakeboard(params)
    return extend(board.lagrangian, board.constraint_forms, 5)


def initial_state_from_momenta(
    params: SnakeboardParams | None = None,
    *,
    c1=1.0,
    c2=1.0,
    c4=1.0,
    c6=1.0,
    c7=1.0,
    theta=0.0,
    phi=0.2,
    thetadot=0.0,
    phidot=0.0,
    x=0.0,
    y=0.0,
    psi=0.0,
    lambda1=0.0,
    lambda2=0.0,
) -> tuple[Float[Array, "7"], Float[Array, "7"], Float[Array, "7"]]:
    """The consistent (q, q̇, p) of the extended snakeboard from the thesis's data.

    The conserved momenta p₁ = c₁, p₂ = c₂, p₄ = c₄, p₆ = c₆, p₇ = c₇ ((2.11), (2.30)),
    with θ, φ, θ̇, φ̇ and the cyclic x, y, ψ, λ₁, λ₂, fix ẋ, ẏ, ψ̇, λ̇₁, λ̇₂ by the linear
    equations (2.31)–(2.35) (solved in closed form as (2.38)–(2.42)); p₃ and p₅ then
    follow from (2.36)–(2.37). Defaults are the reproduction's: c's = 1, φ = 0.2 rad,
    everything else 0.

    Differentiable in every argument (`jax.grad`, `jax.jacfwd`: the c's, θ, φ, θ̇, φ̇, the
    cyclic coordinates and the `params` leaves); the checks below run on concrete values.

    **Raises:** `ValueError` where (2.31)–(2.35) are singular (sin 2φ = 0, the csc 2φ of
    (2.38)), a value is not finite, or `params` is not a `SnakeboardParams`.

    **Example:** the thesis's start, φ = 0.2 rad and θ = θ̇ = φ̇ = 0: then
    G₁ = cos φ ẏ = c₆ = 1 (2.34) gives ẏ = sec φ, and p₄ = J₀(θ̇ + ψ̇) = c₄ gives ψ̇ = 1:

    ```pycon
    >>> import jaxsnake as js
    >>> q, qdot, p = js.initial_state_from_momenta(js.SnakeboardParams.thesis(), phi=0.2)
    >>> q.shape, round(float(qdot[1]), 9), round(float(qdot[3]), 9)       # (2.9); ẏ; ψ̇
    ((7,), 1.020338845, 1.0)

    ```
    """
    params = SnakeboardParams.thesis() if params is None else params
    if not isinstance(params, SnakeboardParams):
        raise ValueError(f"params must be a SnakeboardParams or None, got {type(params).__name__}")
    values = dict(
        c1=c1,
        c2=c2,
        c4=c4,
        c6=c6,
        c7=c7,
        theta=theta,
        phi=phi,
        thetadot=thetadot,
        phidot=phidot,
        x=x,
        y=y,
        psi=psi,
        lambda1=lambda1,
        lambda2=lambda2,
    )
    for name, v in values.items():
        if is_concrete(v) and not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise ValueError(f"initial value {name} must be finite, got {v!r}")
    f = jnp.result_type(float)
    q = jnp.array([x, y, theta, psi, phi, lambda1, lambda2], dtype=f)
    qdot = jnp.zeros(7, f).at[2].set(thetadot).at[4].set(phidot)
    p = jnp.array([c1, c2, 0.0, c4, 0.0, c6, c7], dtype=f)
    qdot, p, rcond = _complete_extended_state(params, q, qdot, p)
    # Checked where the values are concrete; under jax.grad/jacfwd in any argument the
    # traced ones are skipped (rcond does not depend on the velocities or the c's).
    finite = np.all(np.isfinite(np.asarray(qdot))) if is_concrete(qdot) else True
    if is_concrete(rcond) and not (float(rcond) > RCOND_SINGULAR and finite):
        shown = repr(float(q[4])) if is_concrete(q) else "phi"
        raise ValueError(
            f"the momentum equations (2.31)–(2.35) are singular at phi = {shown} "
            "(sin 2φ = 0: the csc 2φ of (2.38)–(2.42)); no state has these momenta there"
        )
    return q, qdot, p


@jax.jit
def _complete_extended_state(params, q, qdot, p):
    # Compiled: eager, op-by-op autodiff of L₁ takes seconds.
    known_velocity = np.array([False, False, True, False, True, False, False])
    L1 = _snakeboard_L1(params)
    qdot, p = complete_state(L1, q, qdot, p, known_velocity, check=False)
    rows = np.flatnonzero(~known_velocity)
    M = mass_matrix(L1, q, jnp.zeros_like(q))
    return qdot, p, reciprocal_condition(M[np.ix_(rows, rows)])
