"""The reverse-mode rule of the Lagrange–d'Alembert solve (1.47): its pullback by the
adjoint of the linear system, from directional derivatives of L and W.

The solve is x = K(θ)⁻¹ r(θ), with K = [[M, −Aᵀ], [A, 0]] built from M = ∂²L/∂q̇² and the
constraint rows A = [W(q); Bᵀ], and r = [f + F; b] (`lagrange_dalembert`). For a
cotangent x̄ the adjoint z = K⁻ᵀ x̄ gives the pullback as one gradient,

    x̄ · ∂x/∂θ = ∇_θ Φ,    Φ(θ) = z · r(θ) − zᵀ K(θ) x    (z and x held fixed),

and every term of Φ is a directional derivative of L or W: zₙ·M q̈ = ∂²L/∂q̇²(zₙ, q̈),
zₙ·f = ∂L/∂q·zₙ − ∂²L/∂q∂q̇(q̇, zₙ), z·b by Ẇq̇ = ∂(W q̇)/∂q · q̇. Autodiff of the solve
instead transposes the Hessian M(q) entry by entry through its third derivatives; for the
thesis snakeboard with `block_solve` that pullback took 4.2 µs against 1.3 µs here (the
forward evaluation 0.66 µs), the same numbers to 3e-16.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from ._constrained import constraint_drift, lagrange_dalembert_system
from ._linalg import broadcast_matmul, pivoted_lu, pivoted_lu_solve, pivoted_solve


def lagrange_dalembert_with_pullback(
    L, constraint_forms, q, qdot, force, stabilization, prescribed, check: bool, solve
):
    """`lagrange_dalembert` with the reverse-mode rule of this module; the same arguments
    and returns. L and the constraint forms are closure-converted, so that parameters
    they close over (a system's fields) receive their cotangents."""
    L = eqx.filter_closure_convert(L, q, qdot)
    W = None if constraint_forms is None else eqx.filter_closure_convert(constraint_forms, q)
    sol = _solve((L, W, q, qdot, force, stabilization, prescribed), check, solve)
    n = q.shape[0]
    return sol[:n], sol[n:]


@eqx.filter_custom_vjp
def _solve(primal, check, solve):
    K, r = lagrange_dalembert_system(*primal, check)
    return (jnp.linalg.solve if solve is None else solve)(K, r)


@_solve.def_fwd
def _solve_fwd(perturbed, primal, check, solve):
    del perturbed
    K, r = lagrange_dalembert_system(*primal, check)
    if solve is None:  # keep the LU factors: the adjoint solve reuses them
        factors = jsl.lu_factor(K)
        sol = jsl.lu_solve(factors, r)
        return sol, (factors, sol)
    if solve is pivoted_solve:  # likewise its elementwise factors
        factors = pivoted_lu(K)
        sol = pivoted_lu_solve(factors, r)
        return sol, (factors, sol)
    sol = solve(K, r)
    return sol, (K, sol)


@_solve.def_bwd
def _solve_bwd(residuals, cotangent, perturbed, primal, check, solve):
    del perturbed
    matrix, sol = residuals
    if solve is None:
        z = jsl.lu_solve(matrix, cotangent, trans=1)
    elif solve is pivoted_solve:
        z = pivoted_lu_solve(matrix, cotangent, transpose=True)
    else:
        z = solve(matrix.T, cotangent)
    return eqx.filter_grad(_adjoint_residual)(primal, jax.lax.stop_gradient(z), jax.lax.stop_gradient(sol))


def _derivative(fn, x, direction):
    """The directional derivative of `fn` at `x` along `direction` (one `jax.jvp`)."""
    return jax.jvp(fn, (x,), (direction,))[1]


def _adjoint_residual(primal, z, sol):
    """Φ = z·r − zᵀ K sol as a function of the solve's inputs, z and sol fixed."""
    L, W, q, qdot, force, stabilization, prescribed = primal
    n = q.shape[0]
    zn, zc, qddot, mu = z[:n], z[n:], sol[:n], sol[n:]
    # zₙ·(∂L/∂q − ∂²L/∂q∂q̇ q̇ − M q̈)
    value = _derivative(lambda x: L(x, qdot), q, zn)
    value -= _derivative(lambda x: _derivative(lambda v: L(x, v), qdot, zn), q, qdot)
    value -= _derivative(lambda v: _derivative(lambda u: L(q, u), v, zn), qdot, qddot)
    if force is not None:
        value += jnp.dot(zn, force)
    k = 0
    if W is not None:
        Wq = W(q)
        k = Wq.shape[0]
        b = -constraint_drift(W, q, qdot) - stabilization * broadcast_matmul(Wq, qdot)
        value += jnp.dot(zc[:k], b)
        value += jnp.dot(broadcast_matmul(Wq, zn), mu[:k]) - jnp.dot(zc[:k], broadcast_matmul(Wq, qddot))
    if prescribed is not None:
        rows, rows_rhs = prescribed
        zr = zc[k:]
        value += jnp.dot(zr, rows_rhs) + jnp.dot(rows @ zn, mu[k:]) - jnp.dot(zr, rows @ qddot)
    return value
