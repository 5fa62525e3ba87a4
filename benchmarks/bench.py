"""Closed-loop switch benchmark: trustuav's batched engine against scipy, python-control and numba.

Every row solves the same problem, the paper's switch: parent controller G3 flown from
``x0 = [21.0210, 0.0002, 0.0001, 0.0001]`` from t = 0, switch to the child G1 at t_d = 3 s,
the child flies a 10 s horizon (end at t = 13 s), rtol 1e-8, atol 1e-10, state
``x = [V, alpha, theta, q]``, control law ``u = u_ref - G (x - x_ref)`` (no saturation).
Gains, reference point and x0 come from ``src/trustuav/data/paper-values.toml``, the
aircraft from ``src/trustuav/data/langelaan-mav.toml``, both read here as plain TOML.

Rows (the ``engine`` names are a public contract):

``scipy-rk45``
    The baseline: ``scipy.integrate.solve_ivp(method="RK45")`` on a plain Python/NumPy
    vector field (no JAX), two solves (parent 0→3 s, child 3→13 s), n = 1.
``python-control``
    ``control.input_output_response`` on the same vector field wrapped as ``control.nlsys``
    (one closed-loop system per controller, two segments), RK45 at the same tolerances
    (``solve_ivp_method``/``solve_ivp_kwargs``), n = 1.
``numba-dopri5``
    Dormand-Prince 5(4) with Hairer's PI step-size controller and initial step (as in his
    DOPRI5), written in numba ``@njit``, one trajectory at a time in a compiled loop over
    the batch, single-threaded. The compiled limit; compile time excluded.
``trustuav``
    ``trustuav.engine.fly_switches`` at n = 1, 10^3, 10^4, 10^5 (``--quick``: up to 10^4),
    timed warm (one call per batch size first, to compile; up to n = 10^3 a second one sizes a
    sample). Skipped, with a note, when ``trustuav.engine`` is not importable.

The Aerosonde rows (a second structure, against scipy on the same structure): Beard &
McLain's Aerosonde (``src/trustuav/data/aerosonde.toml``, inputs ``[delta_t, delta_e]``,
dynamics in ``src/trustuav/engine/_aerosonde.py``) trimmed at 25 m/s level
(``trustuav.trim``), linearised there (``trustuav.linearize``), two controllers
``trustuav.lfc_family(model, "-5±5.5j,-2±2.5j", count=2, seed=1)`` (LFC1 the parent, LFC2 the
child, both about the trim point), ``x0`` = the trim state + [1.0, 0.01, 0.0, 0.05], the same
t_d, horizon, rtol, atol, batch perturbation and reference (DOP853 at rtol 1e-12, atol 1e-14)
as above. The design uses trustuav (JAX), once, before any timing; the flown field is a plain
Python/NumPy re-implementation of the docstrings' equations (the book's sigmoid, eq. 4.10,
the quadratic root for the propeller speed and the thrust in the advance ratio J), checked at
start-up against ``trustuav.load_aircraft(aerosonde.toml).dynamics`` to 1e-12 relative
(absolute 1e-12 near zero).

``scipy-rk45 aerosonde``
    The Aerosonde's baseline: ``solve_ivp(method="RK45")`` on that field, two solves, n = 1.
``trustuav aerosonde``
    ``fly_switches`` on the Aerosonde at n = 1, 10^3, 10^4 (``--quick``: 1, 10^3); its
    ``ratio_vs_rk45`` and ``rk45_per_traj_ms`` are against ``scipy-rk45 aerosonde``.

Every row carries ``aircraft`` (the aircraft file's name), ``structure`` (its model
structure) and ``baseline`` (the row its ratio is against); the report's ``problems`` holds
the problem of each structure (``problem`` stays the langelaan one).

The batch members at n > 1 are member 0 = the paper's x0 and the others x0 perturbed
(seeded: V ± 0.01 m/s, the other states ± 1e-4), the same set for every engine (each row
at n uses the first n members). ``max_abs_err`` is the largest absolute difference of the
final 4-state vector (t = 13 s) from scipy's DOP853 at rtol 1e-12, atol 1e-14 on the plain
NumPy field, over up to 20 members spread over the batch. ``ratio_vs_rk45`` is how many
times cheaper per trajectory a row is than the ``scipy-rk45`` row of the same run: the
machines are shared, so ratios are what to compare, not milliseconds.

Timing is interleaved, so that a change of load during the run (another process starting)
cannot distort a ratio: after every row's first call (compile, accuracy), k rounds (3 with
``--quick``, 7 otherwise; n = 10^5 joins the first 3) each take, for each row, one
``scipy-rk45`` sample and then one sample of the row (A B A C A D ...), and then, for each
Aerosonde row, one ``scipy-rk45 aerosonde`` sample and one of the row. A sample is one call,
or as many calls as make about 25 ms. ``per_traj_ms`` is the minimum of a row's samples (the
least disturbed), ``ratio_vs_rk45`` the minimum of the k ``scipy-rk45`` samples paired with
them (``rk45_per_traj_ms``) over it, k against k; each row adds
``per_traj_ms_median``, ``per_traj_ms_max``, ``spread`` ((max - min) / min), ``repeats`` (its
samples), ``inner`` (calls a sample) and ``ratio_vs_rk45_paired`` ([min, median, max] of the
ratios within a round); the report adds ``rounds``, ``timing`` and ``load_average`` (before
and after the rounds).

``--supervisor`` (a mode of its own)
    The supervisor's decision latency (docs/supervisor.md): active FCM G3 in its transient
    (flown from x0 to t = 3 s), an instruction naming 4 candidate FCMs (G1, G2, G4 and an LQR
    gain G5), each verified from the current state over a 10 s horizon, 26 monitoring
    samples, rtol 1e-7, in one batched call; then the same with 32 aircraft variants (mass ±1 %,
    C_Lα and C_mα ±10 %, seeded, a gust on V and α; rtol 1e-6 and convergence to 0.04, as in
    missions/profile-uncertain.toml): 128 flights. Medians of warm calls, the two supervisors
    called alternately. Prints ``{"decision_ms", "decision_uncertain_ms", "candidates": 4,
    "variants": 32, ...}`` with ``--json`` (these keys are a contract; more may be added: the
    minima and maxima, ``spread`` and ``uncertain_over_nominal``, the ratio of the minima). The
    cost of the box's corners: ``decision_corners_ms``, the same decision with the 8 corners of
    the box added (one gust phase each: 40 variants), and ``decision_corner_phases_ms``, with the
    corners at 4 gust phases each as in the mission (64 variants).

Run::

    make bench                                           # full run, writes benchmarks/RESULTS.md
    .venv/bin/python benchmarks/bench.py --quick         # < 60 s, readable table
    .venv/bin/python benchmarks/bench.py --quick --json  # exactly one JSON object on stdout
    .venv/bin/python benchmarks/bench.py --markdown benchmarks/RESULTS.md
    .venv/bin/python benchmarks/bench.py --supervisor --json    # the supervisor's decision latency

Progress goes to stderr, so ``--json`` leaves stdout to the one JSON object. The exit status
is 1 when ``trustuav.engine`` is there but a call fails (the other rows are still reported,
the failure is in ``notes``). The numba rows need the ``bench`` extra
(``pip install -e '.[bench]'``); without numba they are skipped with a note. numba keeps its
compiled code in ``benchmarks/__pycache__``.
"""

from __future__ import annotations

import argparse
import datetime
import inspect
import json
import math
import os
import platform
import resource
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy
from scipy.integrate import solve_ivp

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "src" / "trustuav" / "data"

T_D = 3.0
HORIZON = 10.0
RTOL, ATOL = 1e-8, 1e-10
REF_RTOL, REF_ATOL = 1e-12, 1e-14
SEED = 20170
N_REF_MEMBERS = 20
PARENT, CHILD = "G3", "G1"

PROBLEM = (
    f"paper closed loop: {PARENT} from x0 over [0, {T_D:g}] s, switch to {CHILD} at t_d = {T_D:g} s, "
    f"child horizon {HORIZON:g} s (end t = {T_D + HORIZON:g} s), rtol {RTOL:g}, atol {ATOL:g}; "
    "state [V, alpha, theta, q], u = u_ref - G (x - x_ref), no saturation; "
    f"n > 1: member 0 = x0, others x0 + U(±0.01, ±1e-4, ±1e-4, ±1e-4), seed {SEED}; "
    f"max_abs_err: final state vs scipy DOP853 rtol {REF_RTOL:g} atol {REF_ATOL:g}"
)

AEROSONDE = DATA / "aerosonde.toml"
AERO_AIRSPEED = 25.0
AERO_POLES = "-5±5.5j,-2±2.5j"
AERO_FAMILY_SEED = 1
AERO_DX0 = (1.0, 0.01, 0.0, 0.05)
AERO_PARENT, AERO_CHILD = "LFC1", "LFC2"

AERO_PROBLEM = (
    f"Aerosonde (aerosonde.toml) trimmed at {AERO_AIRSPEED:g} m/s level (trustuav.trim), linearised there; "
    f"lfc_family(model, {AERO_POLES!r}, count=2, seed={AERO_FAMILY_SEED}): {AERO_PARENT} from "
    f"x0 = trim + {list(AERO_DX0)} over [0, {T_D:g}] s, switch to {AERO_CHILD} at t_d = {T_D:g} s, "
    f"child horizon {HORIZON:g} s (end t = {T_D + HORIZON:g} s), rtol {RTOL:g}, atol {ATOL:g}; "
    "state [V, alpha, theta, q], u = [delta_t, delta_e] = u_ref - G (x - x_ref) about the trim, "
    f"no saturation; n > 1: member 0 = x0, others x0 + U(±0.01, ±1e-4, ±1e-4, ±1e-4), seed {SEED}; "
    f"max_abs_err: final state vs scipy DOP853 rtol {REF_RTOL:g} atol {REF_ATOL:g} on a plain-NumPy field"
)


# --------------------------------------------------------------------------- the problem
@dataclass(frozen=True)
class Problem:
    """The aircraft's parameters, the two gains, the reference point and x0, as plain floats."""

    params: np.ndarray  # see PARAM_NAMES
    drag_polar: np.ndarray  # highest power first
    G_parent: np.ndarray  # (2, 4)
    G_child: np.ndarray  # (2, 4)
    x_ref: np.ndarray  # (4,)
    u_ref: np.ndarray  # (2,)
    x0: np.ndarray  # (4,)

    def field(self, G: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
        return numpy_field(self, G)


PARAM_NAMES = (
    "mass",
    "wing_area",
    "chord",
    "Iyy",
    "rho",
    "g",
    "CL0",
    "CL_alpha",
    "CL_alphadot",
    "CL_q",
    "CL_de",
    "CD_de",
    "Cm0",
    "Cm_alpha",
    "Cm_q",
    "Cm_de",
)


def load_problem() -> Problem:
    """Read the aircraft and the paper's values from the package's TOML data files."""
    mav = tomllib.loads((DATA / "langelaan-mav.toml").read_text(encoding="utf-8"))
    paper = tomllib.loads((DATA / "paper-values.toml").read_text(encoding="utf-8"))
    flat = {**mav["geometry"], **mav["environment"], **mav["aerodynamics"]}
    flat.setdefault("CD_de", 0.0)
    flat.setdefault("Cm0", 0.0)
    return Problem(
        params=np.array([float(flat[k]) for k in PARAM_NAMES]),
        drag_polar=np.array(flat["drag_polar"], dtype=float),
        G_parent=np.array(paper["controllers"][PARENT]["gain"], dtype=float),
        G_child=np.array(paper["controllers"][CHILD]["gain"], dtype=float),
        x_ref=np.array(paper["reference"]["x"], dtype=float),
        u_ref=np.array(paper["reference"]["u"], dtype=float),
        x0=np.array(paper["simulation"]["x0"], dtype=float),
    )


def batch_x0(prob: Problem, n: int) -> np.ndarray:
    """(n, 4) initial states: member 0 the paper's x0, the others perturbed (seeded)."""
    rng = np.random.default_rng(SEED)
    half_width = np.array([1e-2, 1e-4, 1e-4, 1e-4])
    X0 = prob.x0 + rng.uniform(-1.0, 1.0, size=(n, 4)) * half_width
    X0[0] = prob.x0
    return X0


def numpy_field(prob: Problem, G: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
    """The closed-loop vector field ``f(t, x)`` in plain Python floats / NumPy (no JAX)."""
    m, S, c, Iyy, rho, g, CL0, CLa, CLad, CLq, CLde, CDde, Cm0, Cma, Cmq, Cmde = prob.params.tolist()
    poly = prob.drag_polar.tolist()
    (g00, g01, g02, g03), (g10, g11, g12, g13) = G.tolist()
    xr0, xr1, xr2, xr3 = prob.x_ref.tolist()
    ur0, ur1 = prob.u_ref.tolist()
    half_rho_S_m = 0.5 * rho * S / m  # q̄S/m = half_rho_S_m V²
    rate = rho * S * c / (4.0 * m)
    k = 1.0 + rate * CLad
    pitch = 0.5 * rho * S * c / Iyy  # q̄Sc/Iyy = pitch V²
    cos, sin, array = math.cos, math.sin, np.array

    def f(t, x):
        V, alpha, theta, q = x.tolist()
        e0, e1, e2, e3 = V - xr0, alpha - xr1, theta - xr2, q - xr3
        CT = ur0 - (g00 * e0 + g01 * e1 + g02 * e2 + g03 * e3)
        de = ur1 - (g10 * e0 + g11 * e1 + g12 * e2 + g13 * e3)
        CL = CL0 + CLa * alpha
        CD = 0.0
        for a in poly:
            CD = CD * CL + a
        gamma = theta - alpha
        qSm = half_rho_S_m * V * V
        V_dot = qSm * (CT * cos(alpha) - CD + CDde * de) - g * sin(gamma)
        alpha_dot = (q - qSm / V * CL - rate * CLq * q + g / V * cos(gamma)) / k - qSm / (k * V) * (
            CT * sin(alpha) + CLde * de
        )
        q_dot = pitch * V * V * (Cm0 + Cma * alpha + c / (2.0 * V) * Cmq * q + Cmde * de)
        return array([V_dot, alpha_dot, q, q_dot])

    return f


def check_field(prob: Problem) -> None:
    """The NumPy field (and the numba one, if there) against trustuav's own dynamics, to 1e-12."""
    import trustuav  # JAX is used here only, never inside a timed baseline

    ac = trustuav.Aircraft.default()
    ctrl = trustuav.paper_controllers(ac)
    for name, G in ((PARENT, prob.G_parent), (CHILD, prob.G_child)):
        if not np.array_equal(np.asarray(ctrl[name].gain), G):
            raise SystemExit(f"bench: {name}'s gain in paper-values.toml differs from paper_controllers()")
    rng = np.random.default_rng(1)
    points = [prob.x0, prob.x_ref] + [
        prob.x_ref + rng.uniform(-1, 1, 4) * np.array([3.0, 0.1, 0.1, 0.5]) for _ in range(4)
    ]
    for G in (prob.G_parent, prob.G_child):
        f = numpy_field(prob, G)
        for x in points:
            u = prob.u_ref - G @ (x - prob.x_ref)
            want = np.asarray(ac.dynamics(x, u), dtype=float)
            got = f(0.0, x)
            if not np.allclose(got, want, rtol=0.0, atol=1e-12):
                raise SystemExit(f"bench: NumPy field differs from Aircraft.dynamics at {x}: {got - want}")
            if numba is not None:
                out = np.empty(4)
                _nb_rhs(x, G, prob.x_ref, prob.u_ref, prob.params, prob.drag_polar, out)
                if not np.allclose(out, want, rtol=0.0, atol=1e-12):
                    raise SystemExit(f"bench: numba field differs from Aircraft.dynamics at {x}")


# --------------------------------------------------------------------------- the Aerosonde
@dataclass(frozen=True)
class AeroProblem:
    """The Aerosonde's parameters (the ``[parameters]`` table of aerosonde.toml, plain floats),
    the two gains, the trim point (the controllers' reference point) and x0."""

    params: dict[str, float]
    G_parent: np.ndarray  # (2, 4)
    G_child: np.ndarray  # (2, 4)
    x_ref: np.ndarray  # (4,)
    u_ref: np.ndarray  # (2,) [delta_t, delta_e]
    x0: np.ndarray  # (4,)

    def field(self, G: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
        return aero_numpy_field(self, G)


def load_aerosonde() -> tuple[AeroProblem, tuple]:
    """The Aerosonde problem and ``(aircraft, parent, child)`` for the trustuav row.

    The design (trim, linearisation, the two LFC gains) is trustuav's, done once here, before
    any timing; the parameters are read from the TOML file as plain floats for the NumPy field.
    """
    import trustuav

    ac = trustuav.load_aircraft(AEROSONDE)
    op = trustuav.trim(ac, AERO_AIRSPEED)
    model = trustuav.linearize(ac, op.state, op.input)
    parent, child = trustuav.lfc_family(model, AERO_POLES, count=2, seed=AERO_FAMILY_SEED)
    if (parent.name, child.name) != (AERO_PARENT, AERO_CHILD):
        raise SystemExit(f"bench: lfc_family named its members {parent.name}, {child.name}")
    x_ref, u_ref = np.asarray(parent.x_ref, dtype=float), np.asarray(parent.u_ref, dtype=float)
    for c in (parent, child):
        if not (np.array_equal(np.asarray(c.x_ref), x_ref) and np.array_equal(np.asarray(c.u_ref), u_ref)):
            raise SystemExit(f"bench: the Aerosonde's {c.name} has another reference point")
    raw = tomllib.loads(AEROSONDE.read_text(encoding="utf-8"))["parameters"]
    prob = AeroProblem(
        params={k: float(v) for k, v in raw.items()},
        G_parent=np.array(parent.gain, dtype=float),
        G_child=np.array(child.gain, dtype=float),
        x_ref=x_ref,
        u_ref=u_ref,
        x0=x_ref + np.array(AERO_DX0),
    )
    return prob, (ac, parent, child)


def aero_numpy_field(prob: AeroProblem, G: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
    """The Aerosonde's closed-loop field ``f(t, x)`` in plain Python floats / NumPy (no JAX).

    Written from the equations of ``trustuav/engine/_aerosonde.py``'s docstrings (Beard &
    McLain), in their textbook form rather than the engine's rearrangements: the blending
    sigmoid as eq. 4.10, ``σ = (1 + e^{−M(α−α0)} + e^{M(α+α0)}) / ((1 + e^{−M(α−α0)})(1 +
    e^{M(α+α0)}))`` (finite for |α| < 14 rad), flat-plate lift ``2 sign(α) sin²α cos α``, the
    propeller speed as the quadratic formula's positive root ``(−b + √(b² − 4ac)) / (2a)``,
    thrust ``ρ n² D⁴ C_T(J)`` in the advance ratio ``J = V/(n D)``; then ``V̇ = (T cos α −
    D)/m − g sin γ``, ``α̇ = q − (L + T sin α)/(m V) + (g/V) cos γ``, ``θ̇ = q``, ``q̇ = M_y/J_y``.
    """
    p = prob.params
    m, Jy, S, c, rho, g = (p[k] for k in ("mass", "Jy", "S_wing", "c", "rho", "gravity"))
    CL0, CLa, CLq, CLde = (p[k] for k in ("C_L_0", "C_L_alpha", "C_L_q", "C_L_delta_e"))
    CDp, CDq, CDde = (p[k] for k in ("C_D_p", "C_D_q", "C_D_delta_e"))
    Cm0, Cma, Cmq, Cmde = (p[k] for k in ("C_m_0", "C_m_alpha", "C_m_q", "C_m_delta_e"))
    M, alpha0 = p["M"], p["alpha0"]
    D, KV, KQ, R, i0, V_max = (p[k] for k in ("D_prop", "KV", "KQ", "R_motor", "i0", "V_max"))
    CQ2, CQ1, CQ0 = p["C_Q2"], p["C_Q1"], p["C_Q0"]
    CT2, CT1, CT0 = p["C_T2"], p["C_T1"], p["C_T0"]
    (g00, g01, g02, g03), (g10, g11, g12, g13) = G.tolist()
    xr0, xr1, xr2, xr3 = prob.x_ref.tolist()
    ur0, ur1 = prob.u_ref.tolist()
    induced = 1.0 / (math.pi * p["e"] * p["AR"])  # C_D = C_D_p + C_L,lin² / (π e AR)
    half_rho_S = 0.5 * rho * S
    two_pi = 2.0 * math.pi
    # the motor/propeller balance a Ω² + b Ω + c = 0: a, and b and c as polynomials in V, δt
    qa = rho * D**5 * CQ0 / two_pi**2
    qb1, qb0 = rho * D**4 * CQ1 / two_pi, KQ * KV / R
    qc2, qc_t, qc0 = rho * D**3 * CQ2, KQ * V_max / R, KQ * i0
    thrust_k = rho * D**4
    exp, sin, cos, sqrt, copysign, array = math.exp, math.sin, math.cos, math.sqrt, math.copysign, np.array

    def f(t, x):
        V, alpha, theta, q = x.tolist()
        e0, e1, e2, e3 = V - xr0, alpha - xr1, theta - xr2, q - xr3
        dt = ur0 - (g00 * e0 + g01 * e1 + g02 * e2 + g03 * e3)
        de = ur1 - (g10 * e0 + g11 * e1 + g12 * e2 + g13 * e3)
        # aerodynamics
        ea, eb = exp(-M * (alpha - alpha0)), exp(M * (alpha + alpha0))
        sigma = (1.0 + ea + eb) / ((1.0 + ea) * (1.0 + eb))
        sa, ca = sin(alpha), cos(alpha)
        CL_lin = CL0 + CLa * alpha
        CL = (1.0 - sigma) * CL_lin + sigma * 2.0 * copysign(sa * sa, alpha) * ca
        CD = CDp + CL_lin * CL_lin * induced
        qS = half_rho_S * V * V
        rate = c * q / (2.0 * V)
        lift = qS * (CL + CLq * rate + CLde * de)
        drag = qS * (CD + CDq * rate + CDde * de)
        moment = qS * c * (Cm0 + Cma * alpha + Cmq * rate + Cmde * de)
        # motor and propeller
        b = qb1 * V + qb0
        cc = qc2 * V * V - qc_t * dt + qc0
        omega = (-b + sqrt(b * b - 4.0 * qa * cc)) / (2.0 * qa)
        n = omega / two_pi
        J = V / (n * D)
        thrust = thrust_k * n * n * ((CT2 * J + CT1) * J + CT0)
        gamma = theta - alpha
        V_dot = (thrust * ca - drag) / m - g * sin(gamma)
        alpha_dot = q - (lift + thrust * sa) / (m * V) + g / V * cos(gamma)
        return array([V_dot, alpha_dot, q, moment / Jy])

    return f


def check_aero_field(prob: AeroProblem, aircraft) -> float:
    """The Aerosonde's NumPy field against ``aircraft.dynamics`` (trustuav, JAX) at x0, the trim
    and 4 seeded states about it, both gains: to 1e-12 relative (absolute 1e-12 near zero).
    Returns the largest ``|got - want| / max(|want|, 1)``."""
    rng = np.random.default_rng(1)
    points = [prob.x0, prob.x_ref] + [
        prob.x_ref + rng.uniform(-1, 1, 4) * np.array([3.0, 0.1, 0.1, 0.5]) for _ in range(4)
    ]
    worst = 0.0
    for G in (prob.G_parent, prob.G_child):
        f = aero_numpy_field(prob, G)
        for x in points:
            u = prob.u_ref - G @ (x - prob.x_ref)
            want = np.asarray(aircraft.dynamics(x, u), dtype=float)
            got = f(0.0, x)
            if not np.allclose(got, want, rtol=1e-12, atol=1e-12):
                raise SystemExit(
                    f"bench: Aerosonde NumPy field differs from its dynamics at {x}: {got - want}"
                )
            worst = max(worst, float((np.abs(got - want) / np.maximum(np.abs(want), 1.0)).max()))
    return worst


# --------------------------------------------------------------------------- helpers
SAMPLE_S = 0.025
"""A sample is about this long (``inner`` calls of a fast row), so the timer's resolution and
a call's fixed cost are small beside it."""


def calls_for(seconds_per_call: float) -> int:
    """How many calls make one sample of about :data:`SAMPLE_S` (one at least)."""
    return max(1, round(SAMPLE_S / max(seconds_per_call, 1e-9)))


def timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of ``fn()``, seconds."""
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


@dataclass
class Timer:
    """A row's timed call: one sample is ``inner`` calls of ``fn``, each flying ``n`` trajectories.

    ``samples`` are seconds per trajectory; ``base`` the baseline's sample taken just before
    each of them, ``paired`` the one over the other (the ratio of that round); ``rounds`` caps
    how many rounds the row joins (None: all); ``error`` is set when a sample raised (the row
    is then dropped).
    """

    fn: Callable[[], object]
    n: int
    inner: int = 1
    rounds: int | None = None
    samples: list[float] = field(default_factory=list)
    base: list[float] = field(default_factory=list)
    paired: list[float] = field(default_factory=list)
    error: str | None = None

    def sample(self) -> float:
        t = time.perf_counter()
        for _ in range(self.inner):
            self.fn()
        s = (time.perf_counter() - t) / (self.inner * self.n)
        self.samples.append(s)
        return s


@dataclass
class Pending:
    """A row whose accuracy is known and whose timing is still to come (see :func:`interleave`)."""

    engine: str
    timer: Timer
    err: float
    notes: str
    aircraft: str = "langelaan-mav"
    structure: str = "langelaan"
    baseline: str = "scipy-rk45"  # the engine its ratio is against


def interleave(base: Timer, rows: list[Pending], rounds: int, log: Callable[[str], None]) -> None:
    """``rounds`` rounds of A B A C A D ...: in each round, for each row, one sample of the
    baseline ``base`` and then one of the row, so that a change of load during the run (the
    machines are shared) reaches the baseline and every row alike; each row's time is then the
    minimum of its samples and its ratio the minimum of the baseline samples paired with it
    over that (k against k: the baseline's minimum over all its samples would have more
    chances at a quiet moment than any row). A row whose call raises gets ``timer.error`` and
    takes no further part."""
    interleave_groups([(base, rows)], rounds, log)


def interleave_groups(
    groups: list[tuple[Timer, list[Pending]]], rounds: int, log: Callable[[str], None]
) -> None:
    """:func:`interleave` for several baselines, each with its rows (one group per structure):
    in each round, group after group, each row paired with its own group's baseline."""
    for k in range(rounds):
        t0 = time.perf_counter()
        for base, rows in groups:
            if not rows:
                base.sample()
            for p in rows:
                t = p.timer
                if t.error is not None or (t.rounds is not None and k >= t.rounds):
                    continue
                b = base.sample()
                try:
                    t.paired.append(b / t.sample())
                    t.base.append(b)
                except Exception as e:
                    t.error = f"{p.engine} n={t.n} failed: {type(e).__name__}: {e}"
        log(f"round {k + 1}/{rounds}: {time.perf_counter() - t0:.1f} s")


TIMING = (
    "{rounds} interleaved rounds; in each, for each row, one scipy-rk45 sample and then one sample of the "
    "row (A B A C ...; the Aerosonde rows' baseline is scipy-rk45 aerosonde), so that a change of load "
    "reaches the baseline and the rows alike. per_traj_ms is "
    "the minimum of a row's samples, per_traj_ms_median and per_traj_ms_max the others, spread "
    "(max - min) / min; ratio_vs_rk45 is rk45_per_traj_ms, the minimum of the row's k scipy-rk45 samples, "
    "over the row's minimum (k against k), ratio_vs_rk45_paired the [min, median, max] of the ratios "
    "within a round (the scipy-rk45 sample just before over the row's)"
)


def spread_of(samples: list[float]) -> dict:
    """min, median and max (ms per trajectory) and (max - min) / min of a row's samples."""
    lo, mid, hi = min(samples), statistics.median(samples), max(samples)
    return {
        "per_traj_ms_median": 1e3 * mid,
        "per_traj_ms_max": 1e3 * hi,
        "spread": (hi - lo) / lo,
        "repeats": len(samples),
    }


class Reference:
    """Final states from DOP853 at tight tolerances, cached per batch member."""

    def __init__(self, prob: Problem | AeroProblem, X0: np.ndarray):
        self.X0 = X0
        self.f_parent = prob.field(prob.G_parent)
        self.f_child = prob.field(prob.G_child)
        self.cache: dict[int, np.ndarray] = {}

    def final(self, i: int) -> np.ndarray:
        if i not in self.cache:
            self.cache[i] = two_segments(
                self.f_parent, self.f_child, self.X0[i], "DOP853", REF_RTOL, REF_ATOL
            )
        return self.cache[i]

    def max_abs_err(self, x_final: np.ndarray) -> float:
        """Max |x_final[i] - reference[i]| over up to N_REF_MEMBERS members spread over the batch."""
        n = x_final.shape[0]
        idx = np.unique(np.linspace(0, n - 1, min(n, N_REF_MEMBERS)).round().astype(int))
        return float(max(np.abs(x_final[i] - self.final(i)).max() for i in idx))


def two_segments(f_parent, f_child, x0, method: str, rtol: float, atol: float) -> np.ndarray:
    """Parent over [0, t_d], child over [t_d, t_d + horizon] with scipy; the final state."""
    s1 = solve_ivp(f_parent, (0.0, T_D), x0, method=method, rtol=rtol, atol=atol)
    s2 = solve_ivp(f_child, (T_D, T_D + HORIZON), s1.y[:, -1], method=method, rtol=rtol, atol=atol)
    if not (s1.success and s2.success):
        raise RuntimeError(f"solve_ivp({method}) failed: {s1.message} / {s2.message}")
    return s2.y[:, -1]


# --------------------------------------------------------------------------- numba DOPRI5
# Module-level functions (not closures), so that numba's on-disk cache (cache=True) finds them
# again in the next process. Without numba they stay plain Python and the row is skipped.
try:
    import numba

    _njit = numba.njit(cache=True, error_model="numpy")
except ImportError:  # pragma: no cover
    numba = None

    def _njit(fn):
        return fn


@_njit
def _nb_rhs(x, G, xr, ur, P, poly, out):
    """The closed-loop field into ``out``; ``P`` in PARAM_NAMES order, ``poly`` the drag polar."""
    V, alpha, theta, q = x[0], x[1], x[2], x[3]
    CT = ur[0]
    de = ur[1]
    for j in range(4):
        CT -= G[0, j] * (x[j] - xr[j])
        de -= G[1, j] * (x[j] - xr[j])
    m, S, c, Iyy, rho, g = P[0], P[1], P[2], P[3], P[4], P[5]
    CL = P[6] + P[7] * alpha
    CD = 0.0
    for a in poly:
        CD = CD * CL + a
    rate = rho * S * c / (4.0 * m)
    k = 1.0 + rate * P[8]
    gamma = theta - alpha
    qSm = 0.5 * rho * S / m * V * V
    out[0] = qSm * (CT * math.cos(alpha) - CD + P[11] * de) - g * math.sin(gamma)
    out[1] = (q - qSm / V * CL - rate * P[9] * q + g / V * math.cos(gamma)) / k - qSm / (k * V) * (
        CT * math.sin(alpha) + P[10] * de
    )
    out[2] = q
    pitch = 0.5 * rho * S * c / Iyy * V * V
    out[3] = pitch * (P[12] + P[13] * alpha + c / (2.0 * V) * P[14] * q + P[15] * de)


# Dormand-Prince 5(4): the tableau, the 5th-order weights (row 7, FSAL) and the error weights.
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0
_A64, _A65 = 49.0 / 176.0, -5103.0 / 18656.0
_A71, _A73, _A74, _A75, _A76 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
_E1, _E3, _E4 = 71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0
_E5, _E6, _E7 = -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0
# Hairer's DOPRI5 step-size control: safety, step ratio bounds, PI (Gustafsson) beta.
_SAFE, _FAC1, _FAC2, _BETA = 0.9, 0.2, 10.0, 0.04


@_njit
def _nb_segment(y, t0, t1, G, xr, ur, P, poly, rtol, atol, max_steps, K, counts):
    """Integrate ``y`` in place from t0 to t1; 0 on success, 1 too many steps, 2 not finite.

    ``K`` is (7, 4) scratch; ``counts`` gets [accepted, rejected] steps added.
    """
    n = 4
    yt = np.empty(n)
    y1 = np.empty(n)
    sk = np.empty(n)
    expo1 = 0.2 - _BETA * 0.75
    facold = 1e-4
    hmax = t1 - t0
    _nb_rhs(y, G, xr, ur, P, poly, K[0])
    # Initial step: Hairer's HINIT for order 5.
    dnf = 0.0
    dny = 0.0
    for i in range(n):
        sk[i] = atol + rtol * abs(y[i])
        dnf += (K[0, i] / sk[i]) ** 2
        dny += (y[i] / sk[i]) ** 2
    h = 0.01 if (dnf <= 1e-10 or dny <= 1e-10) else math.sqrt(dny / dnf) * 0.01
    h = min(h, hmax)
    for i in range(n):
        yt[i] = y[i] + h * K[0, i]
    _nb_rhs(yt, G, xr, ur, P, poly, K[1])
    der2 = 0.0
    for i in range(n):
        der2 += ((K[1, i] - K[0, i]) / sk[i]) ** 2
    der2 = math.sqrt(der2) / h
    der12 = max(abs(der2), math.sqrt(dnf))
    h1 = max(1e-6, abs(h) * 1e-3) if der12 <= 1e-15 else (0.01 / der12) ** 0.2
    h = min(100.0 * abs(h), h1, hmax)

    t = t0
    reject = False
    last = False
    for _ in range(max_steps):
        if t + 1.01 * h - t1 > 0.0:
            h = t1 - t
            last = True
        for i in range(n):
            yt[i] = y[i] + h * _A21 * K[0, i]
        _nb_rhs(yt, G, xr, ur, P, poly, K[1])
        for i in range(n):
            yt[i] = y[i] + h * (_A31 * K[0, i] + _A32 * K[1, i])
        _nb_rhs(yt, G, xr, ur, P, poly, K[2])
        for i in range(n):
            yt[i] = y[i] + h * (_A41 * K[0, i] + _A42 * K[1, i] + _A43 * K[2, i])
        _nb_rhs(yt, G, xr, ur, P, poly, K[3])
        for i in range(n):
            yt[i] = y[i] + h * (_A51 * K[0, i] + _A52 * K[1, i] + _A53 * K[2, i] + _A54 * K[3, i])
        _nb_rhs(yt, G, xr, ur, P, poly, K[4])
        for i in range(n):
            yt[i] = y[i] + h * (
                _A61 * K[0, i] + _A62 * K[1, i] + _A63 * K[2, i] + _A64 * K[3, i] + _A65 * K[4, i]
            )
        _nb_rhs(yt, G, xr, ur, P, poly, K[5])
        for i in range(n):
            y1[i] = y[i] + h * (
                _A71 * K[0, i] + _A73 * K[2, i] + _A74 * K[3, i] + _A75 * K[4, i] + _A76 * K[5, i]
            )
        _nb_rhs(y1, G, xr, ur, P, poly, K[6])
        err = 0.0
        for i in range(n):
            ei = h * (
                _E1 * K[0, i] + _E3 * K[2, i] + _E4 * K[3, i] + _E5 * K[4, i] + _E6 * K[5, i] + _E7 * K[6, i]
            )
            si = atol + rtol * max(abs(y[i]), abs(y1[i]))
            err += (ei / si) ** 2
        err = math.sqrt(err / n)
        if not math.isfinite(err):
            return 2
        # PI step-size control (Hairer & Wanner II, DOPRI5); fac is h / h_new.
        fac11 = err**expo1
        fac = fac11 / facold**_BETA
        fac = max(1.0 / _FAC2, min(1.0 / _FAC1, fac / _SAFE))
        hnew = h / fac
        if err <= 1.0:
            counts[0] += 1
            facold = max(err, 1e-4)
            t += h
            for i in range(n):
                y[i] = y1[i]
                K[0, i] = K[6, i]  # first same as last
            if last:
                return 0
            hnew = min(hnew, hmax)
            if reject:
                hnew = min(hnew, h)
            reject = False
        else:
            counts[1] += 1
            hnew = h / min(1.0 / _FAC1, fac11 / _SAFE)
            reject = True
            last = False
        h = hnew
    return 1


@_njit
def _nb_fly_batch(X0, Gp, Gc, xr, ur, P, poly, t_d, horizon, rtol, atol):
    """One trajectory after another: parent to t_d, child for the horizon.

    Returns the final states (B, 4), the status (B,) and the [accepted, rejected] steps (B, 2).
    """
    B = X0.shape[0]
    Xf = np.empty((B, 4))
    status = np.zeros(B, dtype=np.int64)
    steps = np.zeros((B, 2), dtype=np.int64)
    y = np.empty(4)
    K = np.empty((7, 4))
    for b in range(B):
        for i in range(4):
            y[i] = X0[b, i]
        s = _nb_segment(y, 0.0, t_d, Gp, xr, ur, P, poly, rtol, atol, 100000, K, steps[b])
        if s == 0:
            s = _nb_segment(y, t_d, t_d + horizon, Gc, xr, ur, P, poly, rtol, atol, 100000, K, steps[b])
        status[b] = s
        for i in range(4):
            Xf[b, i] = y[i]
    return Xf, status, steps


# --------------------------------------------------------------------------- rows
def row(engine: str, n: int, per_traj_s: float, err: float, **extra) -> dict:
    return {"engine": engine, "n": n, "per_traj_ms": 1e3 * per_traj_s, "max_abs_err": err, **extra}


def finish(p: Pending) -> dict:
    """The row of a timed :class:`Pending`: per_traj_ms is the minimum of its samples."""
    t = p.timer
    calls = f" x {t.inner} calls" if t.inner > 1 else ""
    return row(
        p.engine,
        t.n,
        min(t.samples),
        p.err,
        **spread_of(t.samples),
        inner=t.inner,
        # the baseline's own row (no pairs): its ratio is 1
        ratio_vs_rk45=min(t.base) / min(t.samples) if t.paired else 1.0,
        rk45_per_traj_ms=1e3 * min(t.base if t.paired else t.samples),
        ratio_vs_rk45_paired=[min(q), statistics.median(q), max(q)] if (q := t.paired) else [1.0, 1.0, 1.0],
        notes=f"{p.notes}; min of {len(t.samples)} samples{calls}"
        + (
            f", interleaved with {p.baseline}" if t.paired else ", one before each of the other rows' samples"
        ),
        aircraft=p.aircraft,
        structure=p.structure,
        baseline=p.baseline,
    )


def bench_scipy(prob: Problem | AeroProblem, ref: Reference, engine: str = "scipy-rk45", **tags) -> Pending:
    """The baseline row of ``prob``'s structure; ``tags`` (aircraft, structure, baseline) go to
    its :class:`Pending`."""
    fp, fc = prob.field(prob.G_parent), prob.field(prob.G_child)
    x0 = prob.x0

    def run():
        return two_segments(fp, fc, x0, "RK45", RTOL, ATOL)

    xf = run()
    inner = calls_for(timed(run))
    s1 = solve_ivp(fp, (0.0, T_D), x0, method="RK45", rtol=RTOL, atol=ATOL)
    s2 = solve_ivp(fc, (T_D, T_D + HORIZON), s1.y[:, -1], method="RK45", rtol=RTOL, atol=ATOL)
    return Pending(
        engine,
        Timer(run, 1, inner),
        ref.max_abs_err(xf[None]),
        f"solve_ivp RK45, plain NumPy field; {s1.nfev + s2.nfev} f evaluations, "
        f"{s1.t.size + s2.t.size - 2} steps",
        **tags,
    )


def bench_control(prob: Problem, ref: Reference) -> Pending | str:
    try:
        import control
    except ImportError:
        return "python-control row skipped: control is not installed"
    systems = []
    for name, G in ((PARENT, prob.G_parent), (CHILD, prob.G_child)):
        f = numpy_field(prob, G)
        systems.append(
            control.nlsys(
                lambda t, x, u, params, f=f: f(t, x),
                None,
                inputs=0,
                states=4,
                name=f"closed loop {name}",
            )
        )
    sys_p, sys_c = systems
    kw = {"solve_ivp_method": "RK45", "solve_ivp_kwargs": {"rtol": RTOL, "atol": ATOL}}

    def run():
        r1 = control.input_output_response(sys_p, timepts=[0.0, T_D], initial_state=prob.x0, **kw)
        x1 = r1.states[:, -1]
        r2 = control.input_output_response(sys_c, timepts=[T_D, T_D + HORIZON], initial_state=x1, **kw)
        return r2.states[:, -1]

    xf = run()
    inner = calls_for(timed(run))
    return Pending(
        "python-control",
        Timer(run, 1, inner),
        ref.max_abs_err(xf[None]),
        f"control {control.__version__} nlsys + input_output_response, RK45 via solve_ivp_method/"
        "solve_ivp_kwargs, output at the segment ends only",
    )


def bench_numba(prob: Problem, ref: Reference, X0: np.ndarray, sizes) -> list[Pending] | str:
    if numba is None:
        return "numba-dopri5 rows skipped: numba is not installed (pip install -e '.[bench]')"
    args = (prob.G_parent, prob.G_child, prob.x_ref, prob.u_ref, prob.params, prob.drag_polar)
    t0 = time.perf_counter()
    _nb_fly_batch(X0[:2], *args, T_D, HORIZON, RTOL, ATOL)  # compile, or load numba's on-disk cache
    compile_s = time.perf_counter() - t0
    rows = []
    for n in sizes:
        Xn = np.ascontiguousarray(X0[:n])

        def run(Xn=Xn):
            return _nb_fly_batch(Xn, *args, T_D, HORIZON, RTOL, ATOL)

        t0 = time.perf_counter()
        xf, status, steps = run()
        inner = calls_for(time.perf_counter() - t0)
        bad = int(np.count_nonzero(status))
        acc, rej = steps.mean(axis=0)
        rows.append(
            Pending(
                "numba-dopri5",
                Timer(run, n, inner),
                ref.max_abs_err(xf),
                f"numba {numba.__version__} @njit, Hairer PI controller, single thread; "
                f"{acc:.0f} accepted + {rej:.0f} rejected steps per trajectory; "
                f"first call (compile or cache load) {compile_s:.1f} s"
                + (f"; {bad} members failed" if bad else ""),
            )
        )
    return rows


def bench_trustuav(
    ref: Reference,
    X0: np.ndarray,
    sizes,
    rounds_for,
    failures: list[str],
    flight: tuple | None = None,
    engine: str = "trustuav",
    **tags,
) -> list[Pending] | str:
    """trustuav's rows; an engine that raises or answers in the wrong shape goes to ``failures``.

    ``flight`` is ``(aircraft, parent, child)``, the paper's MAV with G3 → G1 when None;
    ``tags`` (aircraft, structure, baseline) go to each :class:`Pending`."""
    import trustuav

    try:
        from trustuav.engine import fly_switches
    except ImportError as e:
        return f"{engine} rows skipped: trustuav.engine.fly_switches is not importable yet ({e})"
    if flight is None:
        ac = trustuav.Aircraft.default()
        ctrl = trustuav.paper_controllers(ac)
        parent, child = ctrl[PARENT], ctrl[CHILD]
    else:
        ac, parent, child = flight
    solver = inspect.signature(fly_switches).parameters.get("solver")
    solver = f" (default solver {solver.default!r})" if solver is not None else ""
    rows = []
    for n in sizes:
        Xn = np.ascontiguousarray(X0[:n])

        def run(Xn=Xn):
            return fly_switches(ac, parent, child, Xn, T_D, HORIZON, rtol=RTOL, atol=ATOL)

        try:
            t0 = time.perf_counter()
            out = run()  # compile for this batch size
            first_s = time.perf_counter() - t0
            xf = np.asarray(out.x_final, dtype=float)
            status = np.asarray(out.status)
            if xf.shape != (n, 4) or status.shape != (n,):
                raise ValueError(f"x_final {xf.shape}, status {status.shape}; expected ({n}, 4), ({n},)")
            inner = calls_for(timed(run)) if n <= 10**3 else 1  # one warm call sizes a sample
        except Exception as e:
            failures.append(f"{engine} n={n} failed: {type(e).__name__}: {e}")
            continue
        bad = int(np.count_nonzero(status))
        rows.append(
            Pending(
                engine,
                Timer(run, n, inner, rounds=rounds_for(n)),
                ref.max_abs_err(xf),
                f"trustuav.engine.fly_switches{solver}, warm; first call (compile) {first_s:.1f} s"
                + (f"; {bad} members with status != 0" if bad else ""),
                **tags,
            )
        )
    return rows


# --------------------------------------------------------------------------- machine, output
def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        cores = os.cpu_count() or 1
    versions = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__}
    for mod in ("jax", "numba", "control"):
        try:
            versions[mod] = __import__(mod).__version__
        except ImportError:
            versions[mod] = "not installed"
    return {
        "cpu": cpu,
        "cores": cores,
        "os": f"{platform.system()} {platform.release()} {platform.machine()}",
        "versions": versions,
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }


def machine_line(info: dict) -> str:
    v = ", ".join(f"{k} {val}" for k, val in info["versions"].items())
    return f"{info['cpu']}, {info['cores']} cores, {info['os']}; {v}; {info['date']}"


def table(report: dict, structure: str | None = None) -> str:
    """The rows of ``structure`` (all when None) as a Markdown table."""
    head = (
        "engine", "n", "per traj (ms)", "x cheaper than rk45", "max abs err",
        "median (ms)", "max (ms)", "spread", "paired ratios",
    )  # fmt: skip
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] + ["--:"] * (len(head) - 1)) + "|",
    ]
    for r in report["results"]:
        if structure is not None and r.get("structure", "langelaan") != structure:
            continue
        lo, _, hi = r["ratio_vs_rk45_paired"]
        lines.append(
            f"| {r['engine']} | {r['n']} | {r['per_traj_ms']:.4g} | {r['ratio_vs_rk45']:.3g} "
            f"| {r['max_abs_err']:.2e} | {r['per_traj_ms_median']:.4g} | {r['per_traj_ms_max']:.4g} "
            f"| {100 * r['spread']:.0f} % | {lo:.3g} to {hi:.3g} |"
        )
    return "\n".join(lines)


def markdown(report: dict, argv: list[str]) -> str:
    info = report["machine_info"]
    out = [
        "# Benchmark results",
        "",
        f"Generated by `python benchmarks/bench.py {' '.join(argv)}`; do not edit by hand.",
        "",
        "Machine: " + report["machine"],
        "",
        f"- CPU: {info['cpu']} ({info['cores']} cores available)",
        f"- OS: {info['os']}",
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()),
        f"- Date: {info['date']}",
        "",
        "Problem: " + report["problem"] + ".",
        "",
        table(report, "langelaan"),
        "",
    ]
    if any(r.get("structure") == "aerosonde" for r in report["results"]):
        out += [
            "## Aerosonde: trustuav against scipy on the same structure",
            "",
            "Problem: " + report["problems"]["aerosonde"] + ".",
            "",
            table(report, "aerosonde"),
            "",
            "Here `x cheaper than rk45` is against the `scipy-rk45 aerosonde` row, sampled in turn with "
            "each Aerosonde row in the same rounds as above.",
            "",
        ]
    out += [
        "`x cheaper than rk45` is `ratio_vs_rk45`: scipy-rk45's time per trajectory divided by the row's, "
        "both the minimum of the k samples taken in turn in this run (`rk45_per_traj_ms` in the JSON; the "
        "scipy-rk45 row itself is the minimum of all its samples). Compare ratios, not milliseconds: the "
        "machine is shared. `spread` is (max - min) / min of the row's samples, `paired ratios` the lowest "
        "and highest ratio within one round.",
        "",
        f"Timing: {report['timing']}",
        "",
        f"Peak RSS: {report['peak_rss_mb']:.0f} MB.",
        "",
        "Notes:",
        "",
    ]
    out += [f"- {r['engine']} n={r['n']}: {r['notes']}" for r in report["results"] if r.get("notes")]
    out += [f"- {n}" for n in report["notes"]]
    return "\n".join(out) + "\n"


def bench_supervisor(repeats: int = 31) -> dict:
    """Warm median latency of one supervisor decision: 4 candidates, then 32 variants × 4."""
    import trustuav as tu
    from trustuav.supervisor import Settings, Supervisor, fcm_set, sample_variants

    ac = tu.load_aircraft()
    cs = tu.paper_controllers(ac)
    cs["G5"] = tu.lqr(cs["G3"].model, [1.0, 1.0, 1.0, 1.0], [1.0, 1.0], name="G5")
    x = tu.simulate(ac, cs["G3"], tu.paper_x0(), 3.0).states[-1]
    ins = {"do": "fcm", "fcm": ["G1", "G2", "G4", "G5"]}
    settings = Settings(horizon=HORIZON, samples=26, two_hop=False, track_variants=False)

    nominal = fcm_set(cs)
    box = {"mass": 0.01, "CL_alpha": 0.1, "Cm_alpha": 0.1}
    variants, with_corners, with_phases = (
        sample_variants(
            nominal.params, 32, seed=SEED, relative=box, gust=(0.02, 0.001), gust_period=6.0,
            corners=corners, corner_phases=phases,
        )
        for corners, phases in ((False, 1), (True, 1), (True, 4))
    )  # fmt: skip
    # the random variants alone; with the 8 corners of the box (one gust phase each); with the
    # corners at 4 gust phases each (missions/profile-uncertain.toml)
    # as missions/profile-uncertain.toml: a gust keeps every variant off its equilibrium, so
    # convergence is to within 0.04 and the solver runs at rtol 1e-6
    import dataclasses

    settings_u = dataclasses.replace(settings, tolerance=0.04, rtol=1e-6, atol=1e-8)
    sups = (
        Supervisor(nominal, "G3", settings=settings),
        Supervisor(fcm_set(cs, variants=variants), "G3", settings=settings_u),
        Supervisor(fcm_set(cs, variants=with_corners), "G3", settings=settings_u),
        Supervisor(fcm_set(cs, variants=with_phases), "G3", settings=settings_u),
    )
    d, d_u, d_c, d_p = (sup.decide(ins, T_D, x) for sup in sups)  # compile / load
    # interleaved, nominal and uncertain alternately, so that a change of load reaches both
    ts: tuple[list[float], ...] = ([], [], [], [])
    for _ in range(repeats):
        for sup, t in zip(sups, ts):
            t0 = time.perf_counter()
            sup.decide(ins, T_D, x)
            t.append(1e3 * (time.perf_counter() - t0))
    ms, ms_u, ms_c, ms_p = (statistics.median(t) for t in ts)
    verified = [c["name"] for c in d.candidates if c["verified"]]
    certified = _bench_certified_decision(ac, cs, nominal, settings, ins, repeats)
    return {
        "decision_ms": ms,
        "decision_uncertain_ms": ms_u,
        "candidates": len([c for c in d.candidates if c.get("verified") is not None]),
        "variants": variants.count,
        "flights_uncertain": len(d_u.candidates) * variants.count,
        "verified": verified,
        "verified_uncertain": [c["name"] for c in d_u.candidates if c["verified"]],
        "horizon_s": HORIZON,
        "samples": 26,
        "repeats": repeats,
        "machine": machine_line(machine_info()),
        "load_average": list(os.getloadavg()),
        "decision_ms_min": min(ts[0]),
        "decision_ms_max": max(ts[0]),
        "decision_uncertain_ms_min": min(ts[1]),
        "decision_uncertain_ms_max": max(ts[1]),
        "spread": {k: (max(t) - min(t)) / min(t) for k, t in zip(("decision", "decision_uncertain"), ts)},
        "uncertain_over_nominal": min(ts[1]) / min(ts[0]),
        # the cost of the box's corners: the same decision with the 8 corners added (one gust
        # phase each, 40 variants), and at 4 gust phases each (64 variants)
        "decision_corners_ms": ms_c,
        "decision_corners_ms_min": min(ts[2]),
        "decision_corner_phases_ms_min": min(ts[3]),
        "variants_corners": with_corners.count,
        "verified_corners": [c["name"] for c in d_c.candidates if c["verified"]],
        "decision_corner_phases_ms": ms_p,
        "variants_corner_phases": with_phases.count,
        "verified_corner_phases": [c["name"] for c in d_p.candidates if c["verified"]],
        "corners_over_uncertain": min(ts[2]) / min(ts[1]),
        "corner_phases_over_uncertain": min(ts[3]) / min(ts[1]),
        "timing": "decision_ms and decision_uncertain_ms are medians of warm calls, the two supervisors "
        "called alternately (interleaved); spread is (max - min) / min, uncertain_over_nominal the "
        "ratio of the minima (corners_over_uncertain and corner_phases_over_uncertain likewise)",
    } | certified


def _bench_certified_decision(ac, cs, nominal, settings, ins, repeats: int) -> dict:
    """Warm median latency of a decision that a proof certificate settles (docs/supervisor.md,
    *Certificates first*): the same four candidates, the state half way from G4's x_a to the
    boundary of G4's quadratic proof certificate (G1 and G2 have none), so G4 is switched to
    without a flight or a σmax(E) call."""
    import numpy as np

    import trustuav as tu
    from trustuav.supervisor import Supervisor

    cert = tu.proof_certificates(ac, {"G4": cs["G4"]}, budget=30, samples=2000)["G4"]
    if isinstance(cert, str) or cert.level <= 0:
        why = cert if isinstance(cert, str) else "the proof found an empty set (level 0) within its budget"
        return {"decision_certified_us": None, "decision_certified_note": why}
    P = np.asarray(cert.V_spec["P"], float)
    v = np.array([1.0, 0.0, 0.0, 0.0])
    x = cert.center + 0.5 * v / np.sqrt(v @ P @ v / cert.level)
    sup = Supervisor(nominal, "G3", settings=settings, certificates={"G4": cert})
    d = sup.decide(ins, T_D, x)
    if not d.certified or d.flown:
        return {"decision_certified_us": None, "decision_certified_note": f"not certified: {d.reason}"}
    n = max(10 * repeats, 101)
    t: list[float] = []
    for _ in range(n):
        t0 = time.perf_counter()
        sup.decide(ins, T_D, x)
        t.append(1e6 * (time.perf_counter() - t0))
    return {
        "decision_certified_us": statistics.median(t),
        "decision_certified_us_min": min(t),
        "decision_certified_us_max": max(t),
        "decision_certified_repeats": n,
        "decision_certified_to": d.to,
        "decision_certified_level": cert.level,
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, trustuav n up to 10^4 (< 60 s)")
    ap.add_argument("--json", action="store_true", help="print exactly one JSON object, nothing else")
    ap.add_argument("--markdown", metavar="PATH", help="also write the table and machine to PATH")
    ap.add_argument("--supervisor", action="store_true", help="the supervisor's decision latency only")
    args = ap.parse_args(argv)
    if args.supervisor:
        rep = bench_supervisor(11 if args.quick else 31)
        if args.json:
            print(json.dumps(rep))
        else:
            sp = rep["spread"]
            print(
                f"supervisor decision: {rep['decision_ms']:.2f} ms for {rep['candidates']} candidates "
                f"(min {rep['decision_ms_min']:.2f}, max {rep['decision_ms_max']:.2f}, "
                f"spread {100 * sp['decision']:.0f} %); "
                f"{rep['decision_uncertain_ms']:.2f} ms with {rep['variants']} variants "
                f"({rep['flights_uncertain']} flights; min {rep['decision_uncertain_ms_min']:.2f}, "
                f"max {rep['decision_uncertain_ms_max']:.2f}, "
                f"spread {100 * sp['decision_uncertain']:.0f} %); {rep['decision_corners_ms']:.2f} ms with "
                f"the 8 corners too ({rep['variants_corners']} variants), "
                f"{rep['decision_corner_phases_ms']:.2f} ms with them at 4 gust phases "
                f"({rep['variants_corner_phases']}); medians of {rep['repeats']}, interleaved; "
                f"{rep['machine']}; load {rep['load_average'][0]:.1f}"
            )
            if rep["decision_certified_us"] is None:
                print(f"certified decision: not measured ({rep['decision_certified_note']})")
            else:
                print(
                    f"certified decision (a proof certificate settles it, no flight): "
                    f"{rep['decision_certified_us']:.1f} µs (min {rep['decision_certified_us_min']:.1f}, "
                    f"median of {rep['decision_certified_repeats']}; goal ≤ 50 µs)"
                )
        return 0

    t_start = time.perf_counter()

    def log(msg: str) -> None:
        print(f"[bench {time.perf_counter() - t_start:5.1f} s] {msg}", file=sys.stderr, flush=True)

    quick = args.quick
    sizes_trustuav = [1, 10**3, 10**4] if quick else [1, 10**3, 10**4, 10**5]
    sizes_numba = [1, 10**3] if quick else [1, 10**3, 10**4]
    sizes_aero = [1, 10**3] if quick else [1, 10**3, 10**4]
    prob = load_problem()
    X0 = batch_x0(prob, max(sizes_trustuav + sizes_numba))
    ref = Reference(prob, X0)
    check_field(prob)
    log("aerosonde: trim, linearise, lfc_family, field check")
    aero, aero_flight = load_aerosonde()
    aero_check = check_aero_field(aero, aero_flight[0])
    aero_X0 = batch_x0(aero, max(sizes_aero))
    aero_ref = Reference(aero, aero_X0)
    notes: list[str] = []
    pending: list[Pending] = []

    def collect(outcome: Pending | list[Pending] | str) -> None:
        if isinstance(outcome, str):
            notes.append(outcome)  # a skipped row
        elif isinstance(outcome, Pending):
            pending.append(outcome)
        else:
            pending.extend(outcome)

    log("scipy-rk45")
    base = bench_scipy(prob, ref)
    log("python-control")
    collect(bench_control(prob, ref))
    log("numba-dopri5")
    collect(bench_numba(prob, ref, X0, sizes_numba))
    log("trustuav")

    def trustuav_rounds(n: int) -> int | None:
        return 3 if n >= 10**5 else None  # one call at 10^5 is over a thousand scipy-rk45 flights

    failures: list[str] = []
    collect(bench_trustuav(ref, X0, sizes_trustuav, trustuav_rounds, failures))
    log("scipy-rk45 aerosonde")
    tags = {"aircraft": aero_flight[0].name, "structure": "aerosonde", "baseline": "scipy-rk45 aerosonde"}
    aero_base = bench_scipy(aero, aero_ref, "scipy-rk45 aerosonde", **tags)
    log("trustuav aerosonde")
    aero_rows = bench_trustuav(
        aero_ref, aero_X0, sizes_aero, trustuav_rounds, failures, aero_flight, "trustuav aerosonde", **tags
    )
    if isinstance(aero_rows, str):
        notes.append(aero_rows)
        aero_rows = []
    notes.append(
        f"aerosonde: the NumPy field agrees with trustuav.load_aircraft(aerosonde.toml).dynamics to "
        f"{aero_check:.1e} (largest |difference| / max(|value|, 1), 12 state-gain pairs; bound 1e-12)"
    )
    rounds = 3 if quick else 7
    log(f"timing: {rounds} interleaved rounds")
    load_before = list(os.getloadavg())
    interleave_groups([(base.timer, pending), (aero_base.timer, aero_rows)], rounds, log)
    failures += [p.timer.error for p in pending + aero_rows if p.timer.error is not None]
    notes += failures
    results = [finish(p) for p in [base, *pending, aero_base, *aero_rows] if p.timer.error is None]
    info = machine_info()
    notes.append(f"total wall time {time.perf_counter() - t_start:.1f} s" + (" (--quick)" if quick else ""))
    report = {
        "machine": machine_line(info),
        "problem": PROBLEM,
        "problems": {"langelaan": PROBLEM, "aerosonde": AERO_PROBLEM},
        "results": results,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine_info": info,
        "quick": quick,
        "notes": notes,
        "rounds": rounds,
        "timing": TIMING.format(rounds=rounds),
        "load_average": {"before": load_before, "after": list(os.getloadavg())},
    }
    if args.markdown:
        Path(args.markdown).write_text(markdown(report, argv), encoding="utf-8")
        log(f"wrote {args.markdown}")
    if args.json:
        print(json.dumps(report))
    else:
        print("machine: " + report["machine"])
        print(table(report, "langelaan"))
        print("aerosonde (ratios against scipy-rk45 aerosonde):")
        print(table(report, "aerosonde"))
        print(f"peak RSS {report['peak_rss_mb']:.0f} MB")
        for n in notes:
            print("note: " + n)
    for f in failures:
        log("FAILED: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
