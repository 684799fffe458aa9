# ruff: noqa: E501  (the tables keep one case per line)
"""Issue 13: every bad input a clear error, no wrong answer marked valid, no lost or mixed
output. Each case is one row of a table (`pytest.mark.parametrize` with ids), beside the
good cases of the same kind, so that a regression shows as one failing row.

Oracles: the message each error must carry (it names the field or option); the CLI
contract (exit status from the one table in the README, one line on stderr); the bytes of
a folder before and after a refused, failed or interrupted command; central finite
differences for the gradients.

`simulate_batch` goes through exactly `simulate`'s checks (the shared `SimulationOptions`
and `SimulationProblem` checks), so every bad case of `simulate` is run through it too and
raises before anything is compiled.
"""

import argparse
import errno
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake import optimize as opt
from jaxsnake.cli import _output as output
from jaxsnake.cli import main

REPO = Path(__file__).resolve().parents[1]


def rows(table, prefix=""):
    """`pytest.param`s with ids."""
    return [pytest.param(*row[1:], id=f"{prefix}{row[0]}") for row in table]


# --- 1. constructors: dtype, shape, finiteness, the field named --------------------------

P = dict(m=6.0, r=0.3, J0=0.167, J1=0.00167, J=0.06)

CONSTRUCTORS = [
    # (id, factory, error match or None for a good case)
    ("params_good_scalars", lambda: js.SnakeboardParams(**P), None),
    ("params_good_batch", lambda: js.SnakeboardParams(**{**P, "m": [5.0, 6.0], "r": [0.3, 0.4]}), None),
    ("params_good_J_none", lambda: js.SnakeboardParams(m=6.0, r=0.3, J0=0.1, J1=0.01), None),
    ("params_m_empty", lambda: js.SnakeboardParams(**{**P, "m": []}), r"SnakeboardParams\.m must not be empty"),
    ("params_m_none", lambda: js.SnakeboardParams(**{**P, "m": None}), r"SnakeboardParams\.m must be a number"),
    ("params_m_2d", lambda: js.SnakeboardParams(**{**P, "m": [[1.0, 2.0]]}), r"SnakeboardParams\.m must be a scalar or 1-D"),
    ("params_lengths_differ", lambda: js.SnakeboardParams(**{**P, "m": [1.0, 2.0], "r": [1.0, 2.0, 3.0]}), r"SnakeboardParams fields must be scalars or arrays of one shape, got m \(2,\), r \(3,\)"),
    ("params_m_string", lambda: js.SnakeboardParams(**{**P, "m": "x"}), r"SnakeboardParams\.m must be a real number"),
    ("params_m_complex", lambda: js.SnakeboardParams(**{**P, "m": 1 + 2j}), r"SnakeboardParams\.m must be a real number"),
    ("params_m_ragged", lambda: js.SnakeboardParams(**{**P, "m": [1.0, [2.0]]}), r"SnakeboardParams\.m must be a real number"),
    ("params_r_zero", lambda: js.SnakeboardParams(**{**P, "r": 0.0}), r"SnakeboardParams\.r must be positive"),
    ("params_J_nan", lambda: js.SnakeboardParams(**{**P, "J": float("nan")}), r"SnakeboardParams\.J must be finite"),
    ("params_J1_negative_in_batch", lambda: js.SnakeboardParams(**{**P, "J1": [0.1, -0.1]}), r"SnakeboardParams\.J1 must be positive"),
    ("board_good", lambda: js.Snakeboard(js.SnakeboardParams(**P)), None),
    ("board_params_string", lambda: js.Snakeboard("x"), r"Snakeboard\.params must be a SnakeboardParams, got str"),
    ("board_params_dict", lambda: js.Snakeboard(dict(P)), r"Snakeboard\.params must be a SnakeboardParams, got dict"),
    ("disk_good", lambda: js.RollingDisk(m=2.0, R=0.5, I=0.25, J=0.1), None),
    ("disk_m_negative", lambda: js.RollingDisk(m=-1.0), r"RollingDisk\.m must be positive"),
    ("disk_R_nan", lambda: js.RollingDisk(R=float("nan")), r"RollingDisk\.R must be finite"),
    ("disk_I_string", lambda: js.RollingDisk(I="heavy"), r"RollingDisk\.I must be a real number"),
    ("disk_lengths_differ", lambda: js.RollingDisk(m=[1.0, 2.0], R=[1.0, 2.0, 3.0]), r"RollingDisk fields must be scalars or arrays of one shape"),
    ("sinusoidal_good", lambda: js.SinusoidalGait([1.0, 0.5], [1.0, 1.0], [0.0, 3.0]), None),
    ("sinusoidal_good_batch", lambda: js.SinusoidalGait(np.ones((3, 2)), np.ones((3, 2)), np.zeros((3, 2))), None),
    ("sinusoidal_amplitude_nan", lambda: js.SinusoidalGait([np.nan, 0.5], [1.0, 1.0], [0.0, 0.0]), r"SinusoidalGait\.amplitude must be finite"),
    ("sinusoidal_omega_inf", lambda: js.SinusoidalGait([1.0, 0.5], [np.inf, 1.0], [0.0, 0.0]), r"SinusoidalGait\.omega must be finite"),
    ("sinusoidal_phase_nan", lambda: js.SinusoidalGait([1.0, 0.5], [1.0, 1.0], [0.0, np.nan]), r"SinusoidalGait\.phase must be finite"),
    ("sinusoidal_shapes_differ", lambda: js.SinusoidalGait([1.0, 2.0], [1.0], [0.0, 0.0]), r"must have the same shape"),
    ("sinusoidal_scalars", lambda: js.SinusoidalGait(1.0, 1.0, 0.0), r"SinusoidalGait fields must have shape \(m,\)"),
    ("sinusoidal_string", lambda: js.SinusoidalGait("a", [1.0], [0.0]), r"SinusoidalGait\.amplitude must be a real number"),
    ("sinusoidal_from_inputs_nan", lambda: js.SinusoidalGait.from_inputs(psi=(1.0, np.nan), phi=(1.0, 1.0)), r"SinusoidalGait\.omega must be finite"),
    ("fourier_good", lambda: js.FourierGait(0.5, np.zeros((2, 3)), np.ones((2, 3))), None),
    ("fourier_good_omega_zero", lambda: js.FourierGait(0.0, np.ones((2, 1)), np.ones((2, 1))), None),
    ("fourier_K_zero", lambda: js.FourierGait(0.5, np.zeros((2, 0)), np.zeros((2, 0))), r"FourierGait needs at least one harmonic \(K >= 1\)"),
    ("fourier_omega_nan", lambda: js.FourierGait(np.nan, np.zeros((2, 3)), np.zeros((2, 3))), r"FourierGait\.omega must be finite"),
    ("fourier_cos_inf", lambda: js.FourierGait(0.5, np.full((2, 3), np.inf), np.zeros((2, 3))), r"FourierGait\.cos must be finite"),
    ("fourier_sin_nan", lambda: js.FourierGait(0.5, np.zeros((2, 3)), np.full((2, 3), np.nan)), r"FourierGait\.sin must be finite"),
    ("fourier_omega_vector", lambda: js.FourierGait([0.5, 1.0], np.zeros((2, 3)), np.zeros((2, 3))), r"FourierGait\.omega must be a scalar"),
    ("fourier_cos_1d", lambda: js.FourierGait(0.5, np.zeros(3), np.zeros(3)), r"shape \(m, K\)"),
    ("fourier_shapes_differ", lambda: js.FourierGait(0.5, np.zeros((2, 3)), np.zeros((2, 2))), r"shape \(m, K\)"),
    ("constant_good", lambda: js.ConstantSignal([1.0, -2.0]), None),
    ("constant_nan", lambda: js.ConstantSignal([np.nan, 1.0]), r"ConstantSignal\.value must be finite"),
    ("constant_inf", lambda: js.ConstantSignal([np.inf]), r"ConstantSignal\.value must be finite"),
    ("constant_scalar", lambda: js.ConstantSignal(1.0), r"ConstantSignal\.value must have shape \(m,\)"),
    ("constant_empty", lambda: js.ConstantSignal([]), r"ConstantSignal\.value must not be empty"),
]  # fmt: skip


@pytest.mark.parametrize("factory, match", rows(CONSTRUCTORS))
def test_constructors(factory, match):
    """Oracle: a bad value raises `ValueError` naming the class and field at construction
    (not later, deep in JAX); a good one constructs, with float fields."""
    if match is None:
        obj = factory()
        assert all(jnp.issubdtype(x.dtype, jnp.floating) for x in jax.tree_util.tree_leaves(obj))
    else:
        with pytest.raises(ValueError, match=match):
            factory()


def test_constructors_run_under_jit_and_grad():
    """Oracle: the checks skip traced values (dI/dm = r² for J = None, I = m r²), and a
    gait built inside `jit` evaluates to a sin(ωt + δ)."""
    grad = jax.grad(lambda m: js.SnakeboardParams(m=m, r=0.5, J0=0.1, J1=0.1).inertia)(3.0)
    assert float(grad) == pytest.approx(0.25, rel=1e-14)
    value = jax.jit(lambda a: js.SinusoidalGait(a, a, a)(1.0))(jnp.array([0.5, 1.0]))
    np.testing.assert_allclose(value, [0.5 * np.sin(1.0), np.sin(2.0)], rtol=1e-14)


# --- 2. simulate and simulate_batch: the same checks ---------------------------------------

# The good case is exactly `jaxsnake simulate`'s call for FAST below, so the CLI rows
# reuse its compiled integration.
BOARD = js.Snakeboard(js.SnakeboardParams.realistic())
GAIT = js.drive_gait()
TS = 0.01 * np.arange(101)
BASE = dict(t1=1.0, ts=TS, model="nonholonomic", control=js.PrescribedShape(GAIT))

SIMULATE = [
    # (id, changes to BASE (q0/qdot0 replace the state), error match or None)
    ("good", {}, None),
    ("ts_decreasing", dict(ts=TS[::-1]), r"output times ts must be strictly increasing"),
    ("t1_negative", dict(t1=-1.0, ts=None), r"t1 must be greater than t0"),
    ("t1_nan", dict(t1=float("nan"), ts=None), r"t0 and t1 must be finite"),
    ("ts_past_t1", dict(ts=np.linspace(0.0, 2.0, 5)), r"output times ts must lie in \[t0, t1\]"),
    ("model_unknown", dict(model="foo"), r"model must be one of"),
    ("formulation_unknown", dict(formulation="foo"), r"formulation must be one of"),
    ("q0_wrong_length", dict(q0=np.zeros(4)), r"q0 must be a vector of length"),
    ("qdot0_nan", dict(qdot0=np.full(5, np.nan)), r"qdot0 contains NaN or inf"),
    ("rtol_zero", dict(rtol=0.0), r"rtol must be positive"),
    ("qdot0_violates_constraints", dict(qdot0=np.array([0.0, 1.0, 0.0, 0.0, 0.0])), r"qdot0 violates the constraints"),
    ("dt0_zero", dict(dt0=0.0), r"dt0"),
    ("dt0_negative", dict(dt0=-0.01), r"dt0"),
    ("max_steps_zero", dict(max_steps=0), r"max_steps"),
    ("max_steps_negative", dict(max_steps=-5), r"max_steps"),
    ("max_steps_not_integer", dict(max_steps=2.5), r"max_steps"),
    ("stabilization_nan", dict(stabilization=float("nan")), r"stabilization"),
    ("stabilization_negative", dict(stabilization=-1.0), r"stabilization"),
]  # fmt: skip


def _state(changes, batch=None):
    kwargs = dict(BASE)
    kwargs.update(changes)
    q0 = np.asarray(kwargs.pop("q0", np.zeros(5)), float)
    qdot0 = np.asarray(kwargs.pop("qdot0", np.zeros(5)), float)
    if batch is not None:
        q0, qdot0 = np.stack([q0] * batch), np.stack([qdot0] * batch)
    if kwargs["ts"] is not None:
        kwargs["ts"] = jnp.asarray(kwargs["ts"])
    return jnp.asarray(q0), jnp.asarray(qdot0), kwargs


@pytest.mark.parametrize("changes, match", rows(SIMULATE, "simulate-"))
def test_simulate(changes, match):
    """Oracle: the message of each check (simulate's docstring); the good case succeeds
    with every output valid and x, y, θ finite."""
    q0, qdot0, kwargs = _state(changes)
    if match is None:
        traj = js.simulate(BOARD, q0, qdot0, **kwargs)
        assert traj.status_name == "success" and bool(np.all(traj.valid))
        assert np.all(np.isfinite(np.asarray(traj.q)))
    else:
        with pytest.raises(ValueError, match=match):
            js.simulate(BOARD, q0, qdot0, **kwargs)


def _element_1_violates():
    q0, qdot0, kwargs = _state({}, batch=2)
    return q0, qdot0.at[1, 1].set(1.0), kwargs


BATCH = [row for row in SIMULATE if row[0] != "good"]


@pytest.mark.parametrize("changes, match", rows(BATCH, "batch-"))
def test_simulate_batch_checks_as_simulate(changes, match):
    """Oracle: item 1 of issue 13: `simulate_batch` raises for every case `simulate`
    raises for, with the same message (before it compiles anything)."""
    q0, qdot0, kwargs = _state(changes, batch=2)
    with pytest.raises(ValueError, match=match):
        js.simulate_batch(BOARD, q0, qdot0, progress=False, **kwargs)


@pytest.mark.parametrize(
    "make, match",
    rows([("element_1_violates_constraints", _element_1_violates, r"violates the constraints.*batch element 1")], "batch-"),
)  # fmt: skip
def test_simulate_batch_names_the_element(make, match):
    """Oracle: an element's error names its batch index."""
    q0, qdot0, kwargs = make()
    with pytest.raises(ValueError, match=match):
        js.simulate_batch(BOARD, q0, qdot0, progress=False, **kwargs)


@pytest.mark.slow
def test_simulate_batch_good_equals_simulate():
    """Oracle: the good case of the batch equals `simulate` on each element to 1e-12
    (slow: compiles the lane pool)."""
    q0, qdot0, kwargs = _state({}, batch=2)
    batch = js.simulate_batch(BOARD, q0, qdot0, progress=False, **kwargs)
    one = js.simulate(BOARD, q0[0], qdot0[0], **kwargs)
    np.testing.assert_allclose(batch.q[1], one.q, atol=1e-12)
    assert np.all(np.asarray(batch.status) == 0)


# --- 3. initial_state_from_momenta: differentiable in every argument --------------------

POINT = dict(
    c1=1.0, c2=0.8, c4=1.2, c6=0.5, c7=0.7, theta=0.3, phi=0.4, thetadot=0.2, phidot=-0.3,
    x=0.1, y=-0.2, psi=0.5, lambda1=0.05, lambda2=-0.05,
)  # fmt: skip
THESIS = dict(m=3.0, r=0.5, J0=1.0, J1=1.0)


NAMES = (*POINT, *THESIS)


def _state_from(v):
    """(q, q̇, p) concatenated, as a function of every argument and parameter at once."""
    values = dict(zip(NAMES, v, strict=True))
    params = js.SnakeboardParams(**{k: values.pop(k) for k in THESIS})
    return jnp.concatenate(js.initial_state_from_momenta(params, **values))


@pytest.fixture(scope="module")
def derivatives():
    """jacfwd and grad of Σ, each traced and compiled once for all the arguments."""
    v0 = jnp.asarray([{**POINT, **THESIS}[k] for k in NAMES])
    return (
        v0,
        np.asarray(jax.jacfwd(_state_from)(v0)),
        np.asarray(jax.grad(lambda v: jnp.sum(_state_from(v)))(v0)),
    )


@pytest.mark.parametrize("name", NAMES)
def test_initial_state_from_momenta_gradients(derivatives, name):
    """Oracle: central finite differences (h = 1e-6) of (q, q̇, p) in each argument and
    parameter, against `jax.jacfwd`; `jax.grad` of Σ(q, q̇, p) against the same."""
    v0, jac, grad = derivatives
    i, h = NAMES.index(name), 1e-6
    e = np.zeros(len(NAMES))
    e[i] = h
    fd = (np.asarray(_state_from(v0 + e)) - np.asarray(_state_from(v0 - e))) / (2 * h)
    np.testing.assert_allclose(jac[:, i], fd, rtol=1e-6, atol=1e-6)
    assert grad[i] == pytest.approx(fd.sum(), rel=1e-6, abs=1e-6)


@pytest.mark.parametrize(
    "values, match",
    [
        pytest.param(dict(phi=0.0), r"singular at phi = 0\.0", id="phi_zero_singular"),
        pytest.param(dict(phi=float("nan")), r"initial value phi must be finite", id="phi_nan"),
        pytest.param(dict(c1=float("inf")), r"initial value c1 must be finite", id="c1_inf"),
        pytest.param(
            dict(params="x"), r"params must be a SnakeboardParams or None, got str", id="params_str"
        ),
        pytest.param(
            dict(thetadot=float("nan")), r"initial value thetadot must be finite", id="thetadot_nan"
        ),
    ],
)
def test_initial_state_from_momenta_bad_values(values, match):
    """Oracle: (2.31)–(2.35) are singular where sin 2φ = 0; values must be finite; params
    must be a `SnakeboardParams`."""
    values = dict(values)
    params = values.pop("params", js.SnakeboardParams(**THESIS))
    with pytest.raises(ValueError, match=match):
        js.initial_state_from_momenta(params, **values)


# --- 4. losses over a trajectory that stopped early --------------------------------------

T_STOP = 0.55


def _stopped(a, inputs):
    """A `Trajectory` as `simulate` returns one that stopped at T_STOP: rows after the
    stop are NaN (`where`, as `_trajectory.mask_after_stop`), `valid` False there,
    `q_final` the state at the stop. Its rows are smooth functions of the parameter a."""
    ts = jnp.linspace(0.0, 1.0, 11)
    valid = ts <= T_STOP
    t = ts[:, None]
    q = jnp.concatenate([a * t, a**2 * t, jnp.sin(a * t), 0.3 * a * t**2, 0.1 * a * jnp.cos(t)], axis=1)
    qdot = jnp.concatenate(
        [a + 0 * t, a**2 + 0 * t, a * jnp.cos(a * t), 0.6 * a * t, -0.1 * a * jnp.sin(t)], axis=1
    )
    torques = jnp.concatenate([a * jnp.cos(t), a * t], axis=1)
    nan = lambda x: jnp.where(valid[:, None], x, jnp.nan)  # noqa: E731
    s = T_STOP
    q_final = jnp.stack([a * s, a**2 * s, jnp.sin(a * s), 0.3 * a * s**2, 0.1 * a * jnp.cos(s)])
    return js.Trajectory(
        ts=ts, q=nan(q), qdot=nan(qdot), p=nan(qdot), multipliers=nan(q[:, :2]), torques=nan(torques),
        status=jnp.asarray(2), t_stop=jnp.asarray(s), valid=valid, q_final=q_final,
        qdot_final=q_final, p_final=q_final, num_steps=jnp.asarray(10), system=BOARD,
        control=inputs, model="nonholonomic", formulation="lagrangian",
    )  # fmt: skip


TARGET = opt.TargetPose([1.0, 0.5, 0.2])
OBJECTIVES = [
    ("displacement", opt.Displacement((1.0, 0.5))),
    ("net_rotation", opt.NetRotation()),
    ("target_pose", TARGET),
    ("shape_effort_torque_inputs", opt.ShapeEffort()),
    ("shape_effort_prescribed", opt.ShapeEffort()),
    ("torque_effort", opt.TorqueEffort()),
    ("early_stop_penalty", opt.EarlyStopPenalty()),
    ("sum_of_all", opt.Displacement() - 2.0 * opt.ShapeEffort() + opt.TorqueEffort() + TARGET + opt.EarlyStopPenalty()),
    ("augmented_lagrangian", opt.AugmentedLagrangian(opt.TorqueEffort(), TARGET, jnp.array([0.1, -0.2, 0.3]), jnp.asarray(10.0))),
]  # fmt: skip


@pytest.mark.parametrize("objective", [pytest.param(o, id=i) for i, o in OBJECTIVES])
def test_losses_over_a_stopped_trajectory_are_finite(objective, request):
    """Oracle: the README's NaN policy: every shipped objective masks the rows after a stop,
    so over a trajectory that stopped early the loss is finite and its gradient finite
    and equal to central finite differences (h = 1e-6)."""
    prescribed = request.node.callspec.id == "shape_effort_prescribed"
    inputs = js.PrescribedShape(GAIT) if prescribed else js.Torque(GAIT)

    @jax.jit
    def loss(a):
        return objective(_stopped(a, inputs))

    a0, h = 0.8, 1e-6
    value, grad = jax.jit(jax.value_and_grad(loss))(a0)
    assert np.isfinite(float(value)) and np.isfinite(float(grad))
    fd = (float(loss(a0 + h)) - float(loss(a0 - h))) / (2 * h)
    assert float(grad) == pytest.approx(fd, rel=1e-6, abs=1e-8)


def test_a_loss_that_reads_rows_after_the_stop_is_nan():
    """Oracle: the other half of the policy: the rows after a stop are NaN on purpose, so
    a hand-written loss that sums them is NaN (not a silent finite number), while the
    same sum over the valid rows (what the objectives do) is finite."""
    traj = _stopped(0.8, js.Torque(GAIT))
    assert np.isnan(float(jnp.sum(traj.q[:, 0])))
    masked = jnp.sum(jnp.where(traj.valid, traj.q[:, 0], 0.0))
    assert float(masked) == pytest.approx(
        0.8 * sum(t for t in np.linspace(0, 1, 11) if t <= T_STOP), rel=1e-12
    )


# --- 5. load_result and optimize --init --------------------------------------------------

GOOD_RESULT = {
    "task": "drive",
    "gait": {"type": "sinusoidal", "psi": [1.0, 1.0, 0.0], "phi": [0.5, 1.0, 3.0]},
    "params": {"m": 1.0, "r": 1.0, "J0": 0.3, "J1": 0.05, "J": 0.6},
}
GAIT_F = {
    "type": "fourier",
    "omega": 0.5,
    "psi": {"cos": [0.0], "sin": [1.0]},
    "phi": {"cos": [0.0], "sin": [0.5]},
}

RESULTS = [
    # (id, file contents: a JSON-able object, bytes, "DIR" or "MISSING"; match or None)
    ("good_sinusoidal", GOOD_RESULT, None),
    ("good_fourier_without_params", {"gait": GAIT_F}, None),
    ("good_J_null", {**GOOD_RESULT, "params": {"m": 1.0, "r": 1.0, "J0": 0.3, "J1": 0.05, "J": None}}, None),
    ("json_number", 3, r"holds a JSON int, not a result object"),
    ("json_string", "gait", r"holds a JSON str, not a result object"),
    ("json_list", [GOOD_RESULT], r"holds a JSON list, not a result object"),
    ("json_null", None, r"holds a JSON NoneType, not a result object"),
    ("invalid_json", b"{not json", r"is not valid JSON"),
    ("not_utf8", b"\xff\xfe\x00", r"cannot read the result file"),
    ("directory", "DIR", r"is a directory, not a result file"),
    ("missing_file", "MISSING", r"no result file"),
    ("no_gait", {"params": GOOD_RESULT["params"]}, r"has no 'gait' entry"),
    ("gait_not_object", {"gait": 3}, r"the gait entry must be a JSON object"),
    ("gait_unknown_type", {"gait": {"type": "square"}}, r"unknown gait type 'square'"),
    ("gait_psi_number", {"gait": {"type": "sinusoidal", "psi": 1.0, "phi": [1.0, 1.0]}}, r"malformed gait entry"),
    ("gait_psi_text", {"gait": {"type": "sinusoidal", "psi": ["a", 1.0], "phi": [1.0, 1.0]}}, r"could not convert string"),
    ("gait_amplitude_nan", {"gait": {"type": "sinusoidal", "psi": [float("nan"), 1.0], "phi": [1.0, 1.0]}}, r"SinusoidalGait\.amplitude must be finite"),
    ("fourier_K_zero", {"gait": {**GAIT_F, "psi": {"cos": [], "sin": []}, "phi": {"cos": [], "sin": []}}}, r"at least one harmonic"),
    ("fourier_ragged", {"gait": {**GAIT_F, "psi": {"cos": [0.0, 1.0], "sin": [1.0]}}}, r"same length K"),
    ("params_unknown_key", {**GOOD_RESULT, "params": {**GOOD_RESULT["params"], "mass": 2.0}}, r"unknown params key\(s\) \['mass'\]"),
    ("params_null", {**GOOD_RESULT, "params": None}, r"'params' must be an object of m, r, J0, J1, J"),
    ("params_list", {**GOOD_RESULT, "params": [1, 2]}, r"'params' must be an object"),
    ("params_missing_r", {**GOOD_RESULT, "params": {"m": 1.0, "J0": 0.3, "J1": 0.05}}, r"params is missing r"),
    ("params_m_negative", {**GOOD_RESULT, "params": {**GOOD_RESULT["params"], "m": -1.0}}, r"SnakeboardParams\.m must be positive"),
    ("params_m_text", {**GOOD_RESULT, "params": {**GOOD_RESULT["params"], "m": "heavy"}}, r"SnakeboardParams\.m must be a real number"),
]  # fmt: skip


def _result_file(tmp_path, contents) -> Path:
    path = tmp_path / "result.json"
    if contents == "DIR":
        path.mkdir()
    elif contents == "MISSING":
        pass
    elif isinstance(contents, bytes):
        path.write_bytes(contents)
    else:
        path.write_text(json.dumps(contents))
    return path


@pytest.mark.parametrize("contents, match", rows(RESULTS))
def test_load_result(tmp_path, contents, match):
    """Oracle: `load_result`'s docstring: `ValueError` naming the problem; a good file
    gives back the gait (and the parameters) it holds."""
    path = _result_file(tmp_path, contents)
    if match is None:
        gait, params, data = opt.load_result(path)
        assert isinstance(gait, (js.SinusoidalGait, js.FourierGait)) and data == contents
        assert (params is None) == ("params" not in contents)
    else:
        with pytest.raises(ValueError, match=match):
            opt.load_result(path)


@pytest.mark.parametrize(
    "contents, match",
    rows([r for r in RESULTS if r[0] in ("json_number", "json_string", "params_unknown_key", "params_null", "directory", "missing_file")], "init-"),
)  # fmt: skip
def test_optimize_init_bad_file_exits_2(tmp_path, capsys, contents, match):
    """Oracle: the CLI contract: exit 2, one line naming the problem, nothing written."""
    path = _result_file(tmp_path, contents)
    out = tmp_path / "out"
    rc = main(["optimize", "--task", "drive", "--out", str(out), "--init", str(path), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("jaxsnake: error:")
    assert re.search(match, err) and not out.exists()


# --- 6. output folders: checked first, never a user's file lost, staged, manifest --------

FAST = ["--t1", "1", "--dt", "0.01", "--frames", "1", "--boards", "1", "--quiet"]
COMMANDS = {
    "simulate": ["simulate", *FAST],
    "thesis": ["thesis", "--no-progress", "--no-figures", "--t1", "0.1", "--num-points", "3"],
    "constraints": ["constraints", "--system", "landau", "--simulate", "--t1", "0.1"],
    "optimize": [
        "optimize",
        "--task",
        "drive",
        "--iters",
        "1",
        "--outputs",
        "5",
        "--frames",
        "1",
        "--no-progress",
    ],
}


def snapshot(folder: Path) -> dict:
    """Every path under `folder` with its bytes (folders as None)."""
    if not folder.exists():
        return {}
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


def fake_run(folder: Path, command: str, files: dict, force=False) -> None:
    """An earlier, complete run of `command` into `folder`, made by the output module."""
    args = argparse.Namespace(out=str(folder), force=force, argv=["jaxsnake", command, "--out", str(folder)])
    with output.OutputDir.open(args, command) as out:
        for name, text in files.items():
            (out / name).write_text(text)
        out.commit()


def _user_folder(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "notes.txt").write_text("my notes")
    (d / "trajectory.csv").write_text("my own data, not jaxsnake's")
    return d


def _other_command_folder(tmp_path):
    d = tmp_path / "d"
    fake_run(d, "other", {"trajectory.csv": "other"})
    return d


def _changed_own_output(tmp_path):
    d = tmp_path / "d"
    for command in COMMANDS:  # our files for each command, then one edited by the user
        fake_run(d / command, command, {"result.json": "{}", "thesis_lagrangian.csv": "t", "path.png": "p"})
        (d / command / "path.png").write_text("edited by the user")
    return d


def _file(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("precious")
    return path


OUT_CASES = [
    # (id, make the --out path, expected message)
    ("out_is_a_file", _file, r"--out \S+ exists and is not a directory"),
    ("out_under_a_file", lambda t: _file(t) / "sub", r"--out \S+ is not writable: Not a directory"),
    ("out_in_proc", lambda t: Path("/proc/jaxsnake-test"), r"--out /proc/jaxsnake-test is not writable"),
    ("out_in_dev_null", lambda t: Path("/dev/null/x"), r"--out /dev/null/x (exists and is not a directory|is not writable)"),
    ("user_files", _user_folder, r"is not empty and holds files that `jaxsnake \w+` did not write, or that changed since \(notes\.txt, trajectory\.csv\); use --force"),
    ("another_commands_output", _other_command_folder, r"holds the output of `jaxsnake other`; use --force"),
    ("own_output_changed_since", _changed_own_output, r"or that changed since \(path\.png\)"),
]  # fmt: skip


@pytest.fixture
def no_computation(monkeypatch):
    """Every command's first computation raises: a row that reaches one checked too late."""
    import jaxsnake.cli._thesis as cli_thesis

    def computed(*args, **kwargs):
        raise AssertionError("computed before --out was checked")

    monkeypatch.setattr(js, "simulate", computed)
    monkeypatch.setattr(js.simulation, "simulate", computed)  # what the CLI imports
    monkeypatch.setattr(cli_thesis, "reproduce_thesis", computed)
    monkeypatch.setattr(opt, "task_problem", computed)
    monkeypatch.setattr(js.analysis, "analyze_constraints", computed)


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("make, match", rows(OUT_CASES))
def test_out_is_checked_before_computing(tmp_path, capsys, no_computation, command, make, match):
    """Oracle: issue 13 items 2-3: exit 2 with one line before any computation starts
    (`no_computation`), and the folder's bytes unchanged: the run loses nothing of the
    user's."""
    out = make(tmp_path)
    if make is _changed_own_output:
        out = out / command
    before = snapshot(out if out.is_dir() else tmp_path)
    rc = main([*COMMANDS[command], "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("jaxsnake: error:"), err
    assert re.search(match, err), err
    assert snapshot(out if out.is_dir() else tmp_path) == before


def test_output_module_stages_swaps_and_writes_the_manifest_last(tmp_path):
    """Oracle: after a commit the folder holds exactly the new files and a manifest whose
    sizes and SHA-256 match them (`check_folder` finds nothing); a rerun of the same
    command replaces its own outputs and removes the ones it no longer writes; a user's
    file next to them is kept under --force, and without --force refused."""
    d = tmp_path / "d"
    fake_run(d, "simulate", {"a.csv": "1", "b.png": "2"})
    manifest = json.loads((d / "manifest.json").read_text())
    assert set(manifest["files"]) == {"a.csv", "b.png"} and manifest["status"] == "success"
    assert manifest["files"]["a.csv"]["size"] == 1 and len(manifest["files"]["a.csv"]["sha256"]) == 64
    assert manifest["command"] == "simulate" and manifest["version"] == js.__version__
    assert output.check_folder(d) == []
    fake_run(d, "simulate", {"a.csv": "new"})  # same command, unchanged outputs: rewritten
    assert sorted(p.name for p in d.iterdir()) == ["a.csv", "manifest.json"]
    assert (d / "a.csv").read_text() == "new" and output.check_folder(d) == []
    (d / "mine.txt").write_text("user")
    with pytest.raises(js.cli.UsageError, match="use --force"):
        fake_run(d, "simulate", {"a.csv": "newer"})
    fake_run(d, "simulate", {"a.csv": "newer"}, force=True)
    assert (d / "mine.txt").read_text() == "user" and (d / "a.csv").read_text() == "newer"
    (d / "a.csv").write_text("edited")
    assert output.check_folder(d) == ["a.csv differs from manifest.json"]
    (d / "manifest.json").unlink()
    assert "did not complete" in output.check_folder(d)[0]


@pytest.mark.parametrize("failure", [KeyboardInterrupt, OSError, ValueError], ids=lambda e: e.__name__)
@pytest.mark.parametrize("previous", [True, False], ids=["previous_run", "new_folder"])
def test_a_failed_or_interrupted_run_leaves_the_previous_state(tmp_path, failure, previous):
    """Oracle: the folder's bytes before and after a run that fails after writing half its
    files: unchanged, no staging folder left; a folder it created is removed again."""
    d = tmp_path / "d"
    if previous:
        fake_run(d, "thesis", {"a.csv": "old", "b.png": "old"})
    before = snapshot(d)
    args = argparse.Namespace(out=str(d), force=False, argv=None)
    with pytest.raises(failure):
        with output.OutputDir.open(args, "thesis") as out:
            (out / "a.csv").write_text("new")
            raise failure("stopped half way")
    assert snapshot(d) == before and (d.exists() == previous)


def test_a_swallowed_sigint_is_silent_and_still_refuses_the_commit(tmp_path, monkeypatch):
    """Oracle: a SIGINT whose KeyboardInterrupt Python swallows (raised inside `__del__`,
    as JAX's gc callback does on CI) prints nothing, and the commit still refuses: the
    folder keeps its earlier bytes and the one "left as it was" interrupt surfaces."""
    d = tmp_path / "d"
    fake_run(d, "thesis", {"a.csv": "old"})
    before = snapshot(d)
    swallowed = []

    class Collected:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            swallowed.append(sum(range(1000)))  # the handler runs here, inside __del__

    reported = []  # what Python would print as "Exception ignored in ..."
    monkeypatch.setattr(sys, "unraisablehook", lambda info: reported.append(info.exc_type))
    hook = sys.unraisablehook
    args = argparse.Namespace(out=str(d), force=False, argv=None)
    with pytest.raises(KeyboardInterrupt, match="was left as it was"):
        with output.OutputDir.open(args, "thesis") as out:
            (out / "a.csv").write_text("new")
            Collected()  # dropped at once: __del__ runs, its interrupt is swallowed
            assert out.interrupts == [signal.SIGINT] and swallowed == []
            out.commit()
    assert reported == [] and sys.unraisablehook is hook
    assert snapshot(d) == before


@pytest.mark.parametrize("previous", [True, False], ids=["previous_run", "new_folder"])
def test_sigint_as_the_staging_folder_appears_leaves_the_previous_state(tmp_path, monkeypatch, previous):
    """Oracle: the folder's bytes before and after a SIGINT that arrives the moment the
    staging folder exists (what `test_sigint_leaves_the_previous_output` waits for, before
    the command has entered its `with`): unchanged, no staging folder left, a folder the run
    created removed again, and the interrupt is the one "left as it was"."""
    d = tmp_path / "d"
    if previous:
        fake_run(d, "thesis", {"a.csv": "old"})
    before = snapshot(d)
    real_mkdtemp = tempfile.mkdtemp
    sent = []

    def mkdtemp(*args, **kwargs):
        path = real_mkdtemp(*args, **kwargs)
        sent.append(path)
        os.kill(os.getpid(), signal.SIGINT)
        return path

    monkeypatch.setattr(output.tempfile, "mkdtemp", mkdtemp)
    args = argparse.Namespace(out=str(d), force=False, argv=None)
    entered = []
    with pytest.raises(KeyboardInterrupt, match="was left as it was"):
        with output.OutputDir.open(args, "thesis"):
            entered.append(True)
    assert sent and not Path(sent[0]).exists() and entered == []
    assert snapshot(d) == before and (d.exists() == previous)


def test_sigint_during_the_swap_is_held_until_it_is_complete(tmp_path, monkeypatch):
    """Oracle: a SIGINT that arrives while files are being moved into place is held: the
    folder ends with the complete new output (manifest matching), then the interrupt
    surfaces (exit 130 with its one line)."""
    d = tmp_path / "d"
    fake_run(d, "thesis", {"a.csv": "old", "b.png": "old", "c.txt": "old"})
    real_replace = os.replace
    sent = []

    def replace(src, dst):
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)
        real_replace(src, dst)

    monkeypatch.setattr(output.os, "replace", replace)
    args = argparse.Namespace(out=str(d), force=False, argv=None)
    with pytest.raises(KeyboardInterrupt, match="holds the complete new output"):
        with output.OutputDir.open(args, "thesis") as out:
            for name in ("a.csv", "b.png"):
                (out / name).write_text("new")
            out.commit()
    assert sent and output.check_folder(d) == []
    assert sorted(p.name for p in d.iterdir()) == ["a.csv", "b.png", "manifest.json"]
    assert (d / "a.csv").read_text() == "new"


# --- 7. exit codes: the one table, and real runs -----------------------------------------


@pytest.fixture(scope="module")
def previous_simulate(tmp_path_factory):
    """A folder holding a complete earlier `simulate` output (the bytes of a real run)."""
    d = tmp_path_factory.mktemp("prev") / "run"
    assert main(["simulate", "--out", str(d), *FAST]) == 0
    return d


def test_simulate_success_writes_a_complete_folder(previous_simulate, capsys):
    """Oracle: exit 0; the four promised files and a manifest that matches them; a rerun
    of the same command into its own folder needs no --force and leaves it complete."""
    d = previous_simulate
    names = sorted(p.name for p in d.iterdir())
    assert names == ["coordinates.png", "manifest.json", "path.png", "trajectory.csv", "trajectory.gif"]
    assert output.check_folder(d) == []
    manifest = json.loads((d / "manifest.json").read_text())
    assert manifest["argv"][:2] == ["jaxsnake", "simulate"] and manifest["exit_code"] == 0
    assert main(["simulate", "--out", str(d), *FAST]) == 0
    assert output.check_folder(d) == []


def test_simulate_stopped_early_exits_1(tmp_path, capsys):
    """Oracle: φ = 2 sin t reaches π/2 (constraint rank loss) at t = asin(π/4) ≈ 0.903 s < 1:
    exit status 1 (as `thesis`), a one-line warning, the outputs up to the stop written,
    the manifest complete with status "stopped_early"."""
    d = tmp_path / "stop"
    rc = main(["simulate", "--psi", "1,1", "--phi", "2,1", "--out", str(d), *FAST])
    captured = capsys.readouterr()
    assert rc == 1 and "constraint_rank_loss" in captured.out
    assert (
        captured.err.strip().startswith("jaxsnake: warning:") and len(captured.err.strip().splitlines()) == 1
    )
    assert output.check_folder(d) == []
    manifest = json.loads((d / "manifest.json").read_text())
    assert manifest["status"] == "stopped_early" and manifest["exit_code"] == 1
    rows_written = len((d / "trajectory.csv").read_text().splitlines()) - 1
    assert rows_written == int(np.floor(np.arcsin(np.pi / 4) / 0.01)) + 1


def test_force_keeps_the_users_other_files(tmp_path, capsys):
    """Oracle: the fresh check of issue 13: a whole CLI run on an existing, non-empty folder
    loses nothing of the user's: refused without --force (bytes unchanged), and with
    --force only the command's own file names are replaced."""
    d = _user_folder(tmp_path)
    (d / "sub").mkdir()
    (d / "sub" / "deep.txt").write_text("deep")
    before = snapshot(d)
    assert main(["simulate", "--out", str(d), *FAST]) == 2
    assert snapshot(d) == before
    assert main(["simulate", "--overwrite", "--out", str(d), *FAST]) == 0
    after = snapshot(d)
    assert {k: v for k, v in after.items() if k in ("notes.txt", "sub", "sub/deep.txt")} == {
        k: before[k] for k in ("notes.txt", "sub", "sub/deep.txt")
    }
    assert after["trajectory.csv"] != before["trajectory.csv"] and output.check_folder(d) == []
    manifest = json.loads((d / "manifest.json").read_text())
    assert "notes.txt" not in manifest["files"]


def test_io_failure_while_writing_exits_3(previous_simulate, tmp_path, monkeypatch, capsys):
    """Oracle: an OSError while writing (disk full) gives exit 3 with one line, and the
    folder keeps the complete previous output."""
    import jaxsnake.cli._simulate as cli_simulate

    before = snapshot(previous_simulate)

    def full(path, traj):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(cli_simulate, "write_csv", full)
    rc = main(["simulate", "--out", str(previous_simulate), *FAST])
    err = capsys.readouterr().err.strip()
    assert rc == 3 and len(err.splitlines()) == 1 and "No space left on device" in err
    assert snapshot(previous_simulate) == before


@pytest.mark.parametrize(
    "error, code, message",
    [
        pytest.param(js.cli.UsageError("bad option\nsecond line"), 2, "jaxsnake: error: bad option", id="usage_2"),
        pytest.param(ValueError("bad value"), 2, "jaxsnake: error: bad value", id="value_error_2"),
        pytest.param(PermissionError(errno.EACCES, "Permission denied", "/x/y"), 3, "jaxsnake: error: I/O failure /x/y: Permission denied", id="oserror_3"),
        pytest.param(KeyboardInterrupt(), 130, "jaxsnake: interrupted", id="interrupt_130"),
        pytest.param(TypeError("a bug"), 70, "jaxsnake: internal error (a bug; please report it with the traceback above)", id="internal_error_70"),
    ],
)  # fmt: skip
def test_exit_code_table(monkeypatch, capsys, error, code, message):
    """Oracle: the README's table: 2 bad usage, 3 I/O failure, 70 internal error (with the
    traceback), 130 interrupted; one line."""
    import jaxsnake.cli._bench as bench

    def fail(args):
        raise error

    monkeypatch.setattr(bench, "run", fail)
    assert main(["bench", "--list"]) == code
    err = capsys.readouterr().err.strip()
    assert err.splitlines()[-1] == message
    assert len(err.splitlines()) == 1 or code == 70  # a bug also prints its traceback


def test_sigint_leaves_the_previous_output(previous_simulate):
    """Oracle: a real SIGINT to `python -m jaxsnake.cli simulate` while it computes: exit
    130 (not a crash, 139), one line on stderr, the folder byte-for-byte as it was."""
    before = snapshot(previous_simulate)
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "jaxsnake.cli", "simulate", "--out", str(previous_simulate), *FAST]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not any(p.name.startswith(output.STAGING_PREFIX) for p in previous_simulate.iterdir()):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.strip() == f"jaxsnake: interrupted: --out {previous_simulate} was left as it was"
    assert snapshot(previous_simulate) == before
