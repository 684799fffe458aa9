"""Saving and loading optimisation results: gaits as JSON (`result.json`)."""

import json
from pathlib import Path

import numpy as np

from ..inputs import FourierGait, SinusoidalGait
from ..systems import SnakeboardParams


def gait_to_dict(gait) -> dict:
    """A gait as JSON-ready data:
    `{"type": "sinusoidal", "psi": [A, OMEGA, PHASE], "phi": [A, OMEGA, PHASE]}` or
    `{"type": "fourier", "omega": W, "psi": {"cos": [...], "sin": [...]}, "phi": {...}}`.

    **Raises:** `ValueError` for another kind of signal or not two inputs (ψ, φ)."""
    if isinstance(gait, SinusoidalGait):
        a, w, p = (np.asarray(v, float) for v in (gait.amplitude, gait.omega, gait.phase))
        if a.shape != (2,):
            raise ValueError(f"a snakeboard gait has two inputs (psi, phi), got shape {a.shape}")
        return {"type": "sinusoidal"} | {
            k: [float(a[i]), float(w[i]), float(p[i])] for i, k in enumerate(("psi", "phi"))
        }
    if isinstance(gait, FourierGait):
        c, s = np.asarray(gait.cos, float), np.asarray(gait.sin, float)
        if c.shape[0] != 2:
            raise ValueError(f"a snakeboard gait has two inputs (psi, phi), got shape {c.shape}")
        out = {"type": "fourier", "omega": float(np.asarray(gait.omega))}
        for i, k in enumerate(("psi", "phi")):
            out[k] = {"cos": [float(v) for v in c[i]], "sin": [float(v) for v in s[i]]}
        return out
    raise ValueError(f"cannot serialise a {type(gait).__name__}; use SinusoidalGait or FourierGait")


def gait_from_dict(data: dict):
    """The gait described by `gait_to_dict`'s data.

    **Raises:** `ValueError` for an unknown type or malformed entries."""
    try:
        kind = data["type"]
        if kind == "sinusoidal":
            return SinusoidalGait.from_specs(
                psi=[float(v) for v in data["psi"]], phi=[float(v) for v in data["phi"]]
            )
        if kind == "fourier":
            cos = [[float(v) for v in data[k]["cos"]] for k in ("psi", "phi")]
            sin = [[float(v) for v in data[k]["sin"]] for k in ("psi", "phi")]
            if len({len(row) for row in cos + sin}) != 1:
                raise ValueError("all Fourier coefficient lists must have the same length K")
            return FourierGait(float(data["omega"]), cos, sin)
    except (KeyError, TypeError) as err:
        raise ValueError(f"malformed gait entry: {err!r}") from err
    raise ValueError(f"unknown gait type {kind!r}; expected 'sinusoidal' or 'fourier'")


def params_to_dict(params: SnakeboardParams) -> dict:
    out = {name: float(np.asarray(getattr(params, name))) for name in ("m", "r", "J0", "J1")}
    out["J"] = None if params.J is None else float(np.asarray(params.J))
    return out


def save_result(
    path, *, task: str, gait, params: SnakeboardParams, model: str, objective: float, final_state, **extra
) -> Path:
    """Write `result.json`: task, gait, model parameters, objective value, final (x, y, θ)."""
    x, y, theta = (float(v) for v in np.asarray(final_state)[:3])
    data = {
        "task": task,
        "gait": gait_to_dict(gait),
        "model": model,
        "params": params_to_dict(params),
        "objective": float(objective),
        "final_state": {"x": x, "y": y, "theta": theta},
    } | extra
    path = Path(path)
    path.write_text(json.dumps(data, indent=2))
    return path


def load_result(path) -> tuple:
    """Read a `result.json` back: `(gait, params, data)` with the gait and
    `SnakeboardParams` rebuilt and `data` the whole JSON dict.

    **Raises:** `ValueError` for a missing file, invalid JSON or malformed entries."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise ValueError(f"no result file {path}") from err
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not valid JSON: {err}") from err
    if "gait" not in data:
        raise ValueError(f"{path} has no 'gait' entry")
    gait = gait_from_dict(data["gait"])
    params = SnakeboardParams(**data["params"]) if "params" in data else None
    return gait, params, data
