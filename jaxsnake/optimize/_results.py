"""Saving and loading optimisation results: gaits as JSON (`result.json`)."""

import json
from pathlib import Path

import numpy as np

from .._files import atomic_write_text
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
    if not isinstance(data, dict):
        raise ValueError(f"the gait entry must be a JSON object, got {type(data).__name__}: {data!r:.60}")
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
    except (KeyError, TypeError, IndexError) as err:
        raise ValueError(f"malformed gait entry: {err!r}") from err
    raise ValueError(f"unknown gait type {kind!r}; expected 'sinusoidal' or 'fourier'")


def params_to_dict(params: SnakeboardParams) -> dict:
    out = {name: float(np.asarray(getattr(params, name))) for name in ("m", "r", "J0", "J1")}
    out["J"] = None if params.J is None else float(np.asarray(params.J))
    return out


def save_result(
    path, *, task: str, gait, params: SnakeboardParams, model: str, objective: float, final_state, **extra
) -> Path:
    """Write `result.json`: task, gait, model parameters, objective value, final (x, y, θ).

    Atomic: the JSON goes to a temporary file in the same folder, renamed into place, so an
    interrupted write leaves the previous file (or none), never a truncated one."""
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
    atomic_write_text(path, json.dumps(data, indent=2))
    return path


PARAM_FIELDS = ("m", "r", "J0", "J1", "J")


def load_result(path) -> tuple:
    """Read a `result.json` back: `(gait, params, data)` with the gait and
    `SnakeboardParams` rebuilt (`params` None if the file has no "params" entry) and
    `data` the whole JSON dict.

    **Raises:** `ValueError` naming the problem for a missing file, a directory, an
    unreadable file, invalid JSON, JSON that is not an object, a missing or malformed
    "gait" entry, or a "params" entry that is not an object of `m, r, J0, J1[, J]` with
    valid values."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError as err:
        raise ValueError(f"no result file {path}") from err
    except IsADirectoryError as err:
        raise ValueError(f"{path} is a directory, not a result file") from err
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise ValueError(f"cannot read the result file {path}: {reason}") from err
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not valid JSON: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds a JSON {type(data).__name__}, not a result object")
    if "gait" not in data:
        raise ValueError(f"{path} has no 'gait' entry")
    try:
        gait = gait_from_dict(data["gait"])
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err
    params = None
    if "params" in data:
        entry = data["params"]
        if not isinstance(entry, dict):
            raise ValueError(
                f"{path}: 'params' must be an object of {', '.join(PARAM_FIELDS)}, got {entry!r:.60}"
            )
        unknown = sorted(set(entry) - set(PARAM_FIELDS))
        if unknown:
            raise ValueError(f"{path}: unknown params key(s) {unknown}; allowed are {list(PARAM_FIELDS)}")
        missing = [k for k in PARAM_FIELDS[:4] if k not in entry]
        if missing:
            raise ValueError(f"{path}: params is missing {', '.join(missing)}")
        try:
            params = SnakeboardParams(**entry)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{path}: bad params: {err}") from err
    return gait, params, data
