"""How controls enter a simulation: generalised forces or a prescribed shape motion."""

import abc
from collections.abc import Callable

import equinox as eqx
from jaxtyping import Array, Float, PyTree

from ._signals import AbstractSignal


class AbstractInput(eqx.Module):
    """Controls acting on a system's actuated coordinates (its `actuated`): the `control=`
    of `simulate`. Subclasses: `AbstractTorque` (`Torque`, `FeedbackTorque`) and
    `PrescribedShape`."""


class AbstractTorque(AbstractInput):
    """Generalised forces u(t, q, q̇) of shape `(m,)` on the input coordinates, entering
    the equations of motion as F = B u (1.43), (1.47)."""

    @abc.abstractmethod
    def __call__(self, t, q, qdot) -> Float[Array, " m"]:
        """u(t, q, q̇); `q`, `qdot` are the physical coordinates (without λ)."""


class Torque(AbstractTorque):
    """Open-loop torques u(t) = `signal`(t), e.g. a `SinusoidalGait` read as torques [N·m].

    **Arguments:** `signal`, an `AbstractSignal` with one value per actuated coordinate.
    """

    signal: AbstractSignal

    def __call__(self, t, q, qdot):
        return self.signal(t)


class FeedbackTorque(AbstractTorque):
    """State feedback u = `fn`(t, q, q̇, `params`); `params` is a PyTree (differentiable,
    vmappable), `fn` a pure function (static).

    **Arguments:** `fn(t, q, qdot, params) -> u` of shape `(m,)`, `q`, `qdot` the
    physical coordinates `(n,)`; `params`.
    """

    fn: Callable = eqx.field(static=True)
    params: PyTree

    def __call__(self, t, q, qdot):
        return self.fn(t, q, qdot, self.params)


class PrescribedShape(AbstractInput):
    """The input coordinates follow `signal`(t) exactly (a rider moving rotor and wheels);
    the other coordinates are integrated and the torques the motion needs are solved for
    and reported on the trajectory (`Trajectory.torques`).

    **Arguments:** `signal`, an `AbstractSignal` with one value [rad or m] per actuated
    coordinate; the actuated coordinates start on it at t0. Either model, in the
    Lagrangian formulation.
    """

    signal: AbstractSignal
