"""Where a design is built: the reference point (the paper's, a trim, a file or any (x, u)),
its linear model, and the poles the search starts from (given, or free in a region)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import _checks as check
from .._io import tomllib
from .._numerics import sort_poles
from ..controllers.poles import check_poles, parse_poles, representatives
from ..errors import TrustUAVError
from ..model.aircraft import Aircraft
from ..model.linearize import LinearModel, linearize

__all__ = ["DEFAULT_POLES", "design_setup", "parse_pole_region", "reference_model", "reference_point"]

DEFAULT_POLES = "-5±5.5j,-2±2.5j"
"""The poles of the paper's G1 and G2."""


def _read_point(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from .._io import read_data_file

    hint = "give a TOML or JSON file with x = [V, alpha, theta, q] and u = [CT, delta_e]"
    text = read_data_file(path, "reference-point file", TrustUAVError, hint)
    try:
        raw = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise TrustUAVError(f"reference-point file {path} could not be parsed: {e}") from None
    if not isinstance(raw, dict):
        raise TrustUAVError(f"reference-point file {path}: expected a table with x and u; {hint}")
    if isinstance(raw.get("reference"), dict):
        raw = raw["reference"]
    keys = ("x", "u") if "x" in raw or "u" in raw else ("state", "input")
    missing = [k for k in keys if k not in raw]
    if missing:
        raise TrustUAVError(f"reference-point file {path} lacks key {missing[0]!r}; {hint}")
    out = []
    for k, n in zip(keys, (4, 2)):
        v = raw[k]
        ok = isinstance(v, list) and len(v) == n
        ok = ok and all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v)
        if not ok or not np.all(np.isfinite(np.asarray(v, float))):
            raise TrustUAVError(
                f"reference-point file {path}: key {k!r} must be {n} finite numbers, got {v!r}"
            )
        out.append(np.asarray(v, float))
    return out[0], out[1]


def reference_point(
    aircraft: Aircraft,
    at=None,
    *,
    airspeed: float | None = None,
    gamma: float | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """The reference point ``(x_ref, u_ref, label)`` a design is built at.

    Parameters
    ----------
    aircraft : Aircraft
    at : None, "paper", "trim", a path, or a pair (x, u)
        ``None``: the aircraft's default point (:func:`~trustuav.model.paper_data.default_point`:
        the paper's on its structure, else the level trim at the middle of the envelope).
        ``"paper"``: the paper's x_e, u_e (not an equilibrium: each gain flies its own FCM);
        the paper's structure only. ``"trim"``: the exact trim at ``airspeed`` (default
        21.021 m/s on the paper's structure, the envelope's middle on another) and ``gamma``
        (default 0): every gain's auxiliary equilibrium is then that trim. A path: a TOML or
        JSON file holding ``x`` and ``u`` (top level or under ``[reference]``), or
        ``state`` and ``input`` (what ``trustuav trim --json`` prints).
    """
    from ..model.trim import trim

    if (airspeed is not None or gamma is not None) and not (isinstance(at, str) and at == "trim"):
        raise TrustUAVError("--airspeed and --gamma choose a trim: they apply to --at trim only")
    from ..model.paper_data import default_airspeed, default_point, require_paper_structure

    if at is None:
        x, u, label = default_point(aircraft)
    elif isinstance(at, str) and at == "paper":
        require_paper_structure(
            aircraft, "--at paper (the paper's reference point)", "use --at trim [--airspeed V]"
        )
        x, u, label = default_point(aircraft)
    elif isinstance(at, str) and at == "trim":
        V = default_airspeed(aircraft) if airspeed is None else check.real(airspeed, "airspeed")
        g = 0.0 if gamma is None else check.real(gamma, "gamma")
        op = trim(aircraft, V, g)
        x, u = op.state, op.input
        label = f"trim V={V:g} gamma={g:g}"
    elif isinstance(at, (tuple, list)) and len(at) == 2:
        x = check.array(at[0], "x_ref", (4,))
        u = check.array(at[1], "u_ref", (2,))
        label = "given"
    elif isinstance(at, (str, Path)):
        x, u = _read_point(Path(at))
        label = str(at)
    else:
        raise TrustUAVError(f"--at must be 'paper', 'trim' or the path of a file with x and u, got {at!r}")
    why = aircraft.envelope_violation(x)
    if why is not None:
        raise TrustUAVError(
            f"the reference point x = {np.asarray(x).tolist()} is outside the envelope: {why}"
        )
    viol = aircraft.input_violation(u)
    if np.any(viol > 0):
        raise TrustUAVError(
            f"the reference input u = {np.asarray(u).tolist()} is outside the aircraft's input limits"
        )
    return np.asarray(x, float), np.asarray(u, float), label


def reference_model(aircraft: Aircraft, at=None, *, airspeed=None, gamma=None) -> LinearModel:
    """The linear model at :func:`reference_point`'s point."""
    x, u, _ = reference_point(aircraft, at, airspeed=airspeed, gamma=gamma)
    return linearize(aircraft, x, u)


# --------------------------------------------------------------------------- poles
def parse_pole_region(text) -> tuple[tuple[float, float], tuple[float, float]]:
    """``"re=-6:-1.5,im=0.5:8"`` → ``((re_lo, re_hi), (im_lo, im_hi))``: each conjugate pair's
    pole with Im > 0 (and each real pole, by its real part) stays in this box."""
    if isinstance(text, (tuple, list)) and len(text) == 2:
        (a, b), (c, d) = text
        box = {"re": (float(a), float(b)), "im": (float(c), float(d))}
    else:
        if not isinstance(text, str):
            raise TrustUAVError(f"--pole-region must be text like 're=-6:-1.5,im=0.5:8', got {text!r}")
        box = {}
        for part in text.replace(";", ",").split(","):
            if not part.strip():
                continue
            key, _, rng = part.partition("=")
            lo, _, hi = rng.partition(":")
            try:
                box[key.strip()] = (float(lo), float(hi))
            except ValueError:
                raise TrustUAVError(
                    f"--pole-region must read like 're=-6:-1.5,im=0.5:8', got {text!r}"
                ) from None
        if set(box) != {"re", "im"}:
            raise TrustUAVError(f"--pole-region needs re=LO:HI and im=LO:HI, got {text!r}")
    (a, b), (c, d) = box["re"], box["im"]
    if not all(np.isfinite([a, b, c, d])) or not (a < b < 0) or not (0 < c < d):
        raise TrustUAVError(
            "--pole-region must have re_lo < re_hi < 0 (stable) and 0 < im_lo < im_hi, "
            f"got re={a:g}:{b:g}, im={c:g}:{d:g}"
        )
    return (a, b), (c, d)


def design_setup(aircraft, model, at, airspeed, gamma, poles, pole_region):
    ac = aircraft or (model.aircraft if model is not None else Aircraft.default())
    if model is None:
        at_ = at
        if isinstance(at, str) and at == "trim":
            model = reference_model(ac, "trim", airspeed=airspeed, gamma=gamma)
        else:
            if airspeed is not None:
                raise TrustUAVError("--airspeed applies to --at trim only")
            model = reference_model(ac, at_)
    P = parse_poles(DEFAULT_POLES if poles is None else poles)
    P = check_poles(P, model.A, model.B, False)
    region = None if pole_region is None else parse_pole_region(pole_region)
    if region is not None:
        (a, b), (c, d) = region
        reps = representatives(P)
        outside = [r for r in reps if not (a <= r.real <= b and (r.imag == 0 or c <= r.imag <= d))]
        if outside:
            # start from the region's centre where a requested pole lies outside it
            mid = complex((a + b) / 2, (c + d) / 2)
            new = []
            for r in reps:
                q = r if r not in outside else (mid if r.imag else complex(mid.real, 0))
                new += [q, q.conjugate()] if q.imag else [q]
            P = sort_poles(np.asarray(new))
    return model, P, region
