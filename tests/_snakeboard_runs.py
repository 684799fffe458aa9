"""Snakeboard runs shared by the input and nonholonomic tests: tight tolerances and NT
output times, so both files reuse one compilation per input kind."""

import jax.numpy as jnp

import jaxsnake as js

NT = 257
TOL = dict(rtol=1e-12, atol=1e-12)
REALISTIC = js.SnakeboardParams.realistic()
STUDY = js.SnakeboardParams.gait_study()


def run(params, q0, qdot0, inputs, t1, model="nonholonomic"):
    return js.simulate(
        js.Snakeboard(params),
        q0,
        qdot0,
        t1=t1,
        ts=jnp.linspace(0.0, t1, NT),
        model=model,
        control=inputs,
        **TOL,
    )
