"""An FCM library: a named set of synthesised controllers, one per flight control mode, and
the trust matrix between them (docs/design-for-trust.md).

- :func:`load_spec`, :func:`build_library`: design a library from a spec such as the shipped
  ``data/fcm-library-spec.toml`` (hold, climbs and descents at chosen γ*);
- :func:`save_library`, :func:`load_library`: the controller file ``trustuav design --save``
  writes, with its ``[reference]`` and an ``[controllers.NAME.fcm]`` table per member (x_a,
  γ, climb rate, the input at x_a, κ, poles); ``load_controllers`` reads it too, and
  ``--controllers library`` loads the shipped ``data/fcm-library.toml``;
- :func:`trust_matrix`: for every ordered pair (parent, child), whether the switch verifies
  from the parent's steady state (SSTT) and the fraction of decision times from x0 for which
  it verifies (TTT), input limits enforced, as a :class:`TrustMatrix` (``to_dict`` for JSON,
  ``to_xarray``, ``plot``; :func:`plot_trust_matrix` draws its dict too); with proof
  certificates, which switches are also *certified* (:mod:`trustuav.certify.switch`).

Every flight goes through the engine's batched kernels (``switch_batch``, ``child_batch``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .. import _checks as check
from ..controllers.controller import Controller, controller_arg
from ..controllers.files import library_path
from ..controllers.poles import format_pole
from ..errors import ArgumentError, ControllerFileError, TrustUAVError
from ..model.aircraft import Aircraft, aircraft_arg, schema_message
from ..options import CHECK_SOLVER

__all__ = [
    "DEFAULT_TD_GRID",
    "MAX_MATRIX_SWITCHES",
    "Library",
    "LibrarySpecError",
    "TrustMatrix",
    "build_library",
    "library_path",
    "load_library",
    "load_spec",
    "matrix_arguments",
    "plot_trust_matrix",
    "save_library",
    "spec_path",
    "switch_verdicts",
    "trust_matrix",
]

DEFAULT_TD_GRID = tuple(float(t) for t in np.arange(1.0, 20.01, 1.0))
"""Decision times of the TTT fraction: 1, 2, ..., 20 s."""
HORIZON = 30.0
"""How long the child flies after a switch, s (as ``trust``)."""
N_SAMPLES = 3001
"""Samples of the child's flight checked for Hurwitz-ness and the input limits (every 0.01 s)."""
MAX_MEMBERS = 8
"""Most FCMs one library holds (each member's transients from the others' steady states are
covered: at most 8 starting states, x0 among them)."""


MAX_MATRIX_SWITCHES = 100_000
"""Most switches one trust matrix flies (n (n − 1) ordered pairs × (decision times + 1)): the
shipped library's is 420."""


class LibrarySpecError(TrustUAVError):
    """A library spec is missing, not TOML, or does not follow the schema."""


def spec_path() -> Path:
    """The shipped spec it is built from, ``data/fcm-library-spec.toml``."""
    return Path(str(resources.files("trustuav") / "data" / "fcm-library-spec.toml"))


# --------------------------------------------------------------------------- verdicts
def _policy(input_policy: str) -> tuple[float, bool]:
    from ..options import INPUT_POLICIES

    check.choice(input_policy, "input_policy", INPUT_POLICIES)
    return float(input_policy == "saturate"), input_policy == "check"


def _x_a(c: Controller) -> np.ndarray:
    from ..analysis.equilibria import auxiliary_equilibrium

    return auxiliary_equilibrium(c).state


def _settings(B: int, tol: float, input_policy: str) -> tuple:
    """The verification kernels' common trailing arguments for a batch of ``B``: the
    convergence tolerance, the solver's tolerances, no state bounds beyond the envelope, and
    the input policy (saturate, check)."""
    sat, chk = _policy(input_policy)
    full = lambda v: np.full(B, float(v))  # noqa: E731
    return (
        full(tol),
        full(CHECK_SOLVER.rtol),
        full(CHECK_SOLVER.atol),
        np.full((B, 4), -np.inf),
        np.full((B, 4), np.inf),
        full(sat),
        np.full(B, chk, bool),
    )


def _run(kernel, args, B: int):
    """A verification kernel over the batch, with the library's sample count and solver."""
    from ..engine._api import run_chunked

    return run_chunked(
        kernel, args, B, n_samples=N_SAMPLES, solver=CHECK_SOLVER.solver, max_steps=CHECK_SOLVER.max_steps
    )


def _switches(pairs, x0, t_ds, horizon, tol, input_policy, x_as, *, with_stop=False):
    """Verdicts of parent → child switched at each ``t_d`` after flying the parent from ``x0``:
    ``pairs`` [(parent, child)], one batch for all of them. Returns (P, T) booleans, and with
    ``with_stop`` also (P, T, 4) the states where the children's flights ended."""
    from ..engine._api import broadcast, stack
    from ..engine._status import Verdict
    from ..engine._verify import switch_batch

    t_ds = np.asarray(t_ds, float)
    T = t_ds.size
    B = len(pairs) * T
    if B == 0:
        ok = np.zeros((len(pairs), T), bool)
        return (ok, np.zeros((len(pairs), T, 4))) if with_stop else ok
    ac = pairs[0][0].aircraft
    gp = stack([p.gains for p, _ in pairs for _ in range(T)])
    gc = stack([c.gains for _, c in pairs for _ in range(T)])
    xa = np.stack([x_as[c.name] for _, c in pairs for _ in range(T)])
    full = lambda v: np.full(B, float(v))  # noqa: E731
    args = (
        broadcast(ac.params, B),
        gp,
        gc,
        np.broadcast_to(np.asarray(x0, float), (B, 4)),
        np.tile(t_ds, len(pairs)),
        full(horizon),
        xa,
        *_settings(B, tol, input_policy),
    )
    _, m = _run(switch_batch, args, B)
    ok = (np.asarray(m.verdict) == Verdict.TRUSTABLE).reshape(len(pairs), T)
    if with_stop:
        return ok, np.asarray(m.x_stop, float).reshape(len(pairs), T, 4)
    return ok


def _steady(pairs, horizon, tol, input_policy, x_as):
    """Verdicts of each child flown from its parent's auxiliary equilibrium (SSTT), and (B, 4)
    the states where the flights ended."""
    from ..engine._api import broadcast, stack
    from ..engine._status import Verdict
    from ..engine._verify import child_batch

    B = len(pairs)
    if B == 0:
        return np.zeros(0, bool), np.zeros((0, 4))
    ac = pairs[0][0].aircraft
    full = lambda v: np.full(B, float(v))  # noqa: E731
    y = np.stack([np.r_[x_as[p.name], 0.0, 0.0] for p, _ in pairs])
    args = (
        broadcast(ac.params, B),
        stack([c.gains for _, c in pairs]),
        y,
        full(0.0),
        full(horizon),
        np.stack([x_as[c.name] for _, c in pairs]),
        *_settings(B, tol, input_policy),
        np.ones(B, bool),
    )
    m = _run(child_batch, args, B)
    return np.asarray(m.verdict) == Verdict.TRUSTABLE, np.asarray(m.x_stop, float)


def switch_verdicts(
    parent: Controller,
    child: Controller,
    x0,
    t_d,
    *,
    horizon: float = HORIZON,
    tol: float = 1e-4,
    input_policy: str = "check",
) -> np.ndarray:
    """Whether the switch parent → child verifies at each decision time ``t_d`` (the parent
    flown from ``x0``), as :func:`trustuav.analysis.trust.verify_switch` decides it, batched."""
    controller_arg(parent, "parent")
    controller_arg(child, "child")
    x0 = check.state_arg(x0, "x0")
    t = _times(t_d, "t_d")
    _policy(input_policy)
    horizon, tol = check.positive(horizon, "horizon", " s"), check.positive(tol, "tol")
    x_as = {parent.name: _x_a(parent), child.name: _x_a(child)}
    return _switches([(parent, child)], x0, t, horizon, tol, input_policy, x_as)[0]


def _times(value, arg: str) -> np.ndarray:
    """Decision times: one or more positive finite numbers, as a flat float array."""
    if isinstance(value, (str, bytes)):
        raise check.wrong(arg, "decision times (numbers, s)", value)
    try:
        t = np.asarray(value, float).reshape(-1)
    except (TypeError, ValueError):
        raise check.wrong(arg, "decision times (numbers, s)", value) from None
    if t.size == 0 or not np.all(np.isfinite(t)) or not np.all(t > 0):
        raise TrustUAVError("the decision times must be positive finite numbers")
    return t


@dataclass(frozen=True, eq=False)
class TrustMatrix:
    """:func:`trust_matrix`'s result: row = parent, column = child, ``None`` on the diagonal.

    The fields are plain JSON values (lists, floats, booleans), exactly the keys of
    ``trustuav library matrix --json``; :meth:`to_dict` gives them as that dict,
    :meth:`from_dict` reads it back, :meth:`to_xarray` gives the matrices as a Dataset and
    :meth:`plot` draws them.

    Attributes
    ----------
    names : list of str
        The controllers, in order (rows and columns).
    sstt : list of list of bool or None
        ``sstt[i][j]``: the switch i → j verifies from i's auxiliary equilibrium.
    ttt_fraction : list of list of float or None
        ``ttt_fraction[i][j]``: the fraction of ``t_d`` for which the switch i → j verifies
        with i flown from ``x0`` until t_d.
    t_d : list of float
        The decision times, s.
    x0 : list of float
        The initial state of the TTT flights.
    input_policy : str
    sstt_verified, sstt_pairs : int
        How many of the ordered pairs verify from the steady state, of how many.
    ttt_mean : float
        The mean TTT fraction over the pairs.
    fcm : dict
        Per controller: ``{"gamma", "input", "within_limits"}`` of its auxiliary equilibrium.
    input_names : list of str
        The aircraft's inputs, the order of each ``input`` (``["CT", "delta_e"]`` on the
        paper's MAV).
    sstt_certified : list of list of bool or None, or None
        ``sstt_certified[i][j]``: the switch i → j is *certified* from i's auxiliary
        equilibrium: its flight verified and ended inside j's proof certificate by the margin
        (:mod:`trustuav.certify.switch`), so j converges for all time, not only until the
        horizon. None (the whole key) when no certificates were asked for ("not asked").
    sstt_certified_code : list of list of str or None, or None
        Why each SSTT switch is or is not certified: a
        :class:`~trustuav.certify.switch.CertCode` key (``"certified"``, ``"refuted"``,
        ``"no_certificate"``, ``"not_entered"``); None when not asked.
    ttt_certified_fraction : list of list of float or None, or None
        Like ``ttt_fraction``, the fraction of ``t_d`` for which the switch is certified; None
        when not asked.
    sstt_certified_count : int or None
        How many of the ordered pairs are certified from the steady state (of
        ``sstt_pairs``); None when not asked.
    certificates : dict or None
        Per controller, the proof certificate used: ``{"method", "guarantee", "input_policy",
        "level", "box_fraction"}``, or ``{"reason"}`` why there is none; None when not asked.
    """

    names: list
    sstt: list
    ttt_fraction: list
    t_d: list
    x0: list
    input_policy: str
    sstt_verified: int
    sstt_pairs: int
    ttt_mean: float
    fcm: dict
    input_names: list = field(default_factory=lambda: ["CT", "delta_e"])
    sstt_certified: list | None = None
    sstt_certified_code: list | None = None
    ttt_certified_fraction: list | None = None
    sstt_certified_count: int | None = None
    certificates: dict | None = None

    @property
    def certified_asked(self) -> bool:
        """Whether certificates were asked for (the ``*certified*`` keys then hold values)."""
        return self.sstt_certified is not None

    def to_dict(self) -> dict:
        """The JSON-ready dict (``trustuav library matrix --json``), a deep copy."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping) -> TrustMatrix:
        """The inverse of :meth:`to_dict` (e.g. a cached or saved JSON result)."""
        if not isinstance(d, Mapping):
            raise check.wrong("d", "a dict (TrustMatrix.to_dict())", d)
        missing = [
            f.name
            for f in fields(cls)
            if f.name not in d and f.default is MISSING and f.default_factory is MISSING
        ]
        if missing:
            raise TrustUAVError(f"a trust matrix needs the keys {', '.join(missing)}")
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})

    def to_xarray(self):
        """An ``xarray.Dataset`` with dims ``parent`` and ``child`` (both ``names``):
        ``sstt`` (1.0 verified, 0.0 not) and ``ttt_fraction``, NaN on the diagonal; with
        ``t_d`` and ``x0`` (dim ``state``), the FCMs' ``gamma``, ``u_a`` (the input at x_a,
        dims ``controller``, ``input``) and ``within_limits`` (dim ``controller``), and
        ``input_policy`` and the counts as attributes."""
        import xarray as xr

        from ..model.aircraft import STATE_NAMES

        def grid(rows):
            return np.array([[np.nan if v is None else float(v) for v in row] for row in rows], float)

        names = list(self.names)
        pc = ("parent", "child")
        f = [self.fcm[n] for n in names]
        certified = {}
        if self.sstt_certified is not None:
            certified["sstt_certified"] = (
                pc,
                grid(self.sstt_certified),
                {"long_name": "certified from the parent's x_a (flight verified, ended in a proof set)"},
            )
        if self.ttt_certified_fraction is not None:
            certified["ttt_certified_fraction"] = (
                pc,
                grid(self.ttt_certified_fraction),
                {"long_name": "fraction of t_d certified"},
            )
        return xr.Dataset(
            {
                "sstt": (pc, grid(self.sstt), {"long_name": "verified from the parent's x_a (SSTT)"}),
                "ttt_fraction": (pc, grid(self.ttt_fraction), {"long_name": "fraction of t_d verified"}),
                "t_d": ("t_d", np.asarray(self.t_d, float), {"units": "s"}),
                "x0": ("state", np.asarray(self.x0, float)),
                "gamma": ("controller", np.array([v["gamma"] for v in f], float), {"units": "rad"}),
                "u_a": (
                    ("controller", "input"),
                    np.array([v["input"] for v in f], float),
                    {"long_name": "the input at x_a"},
                ),
                "within_limits": ("controller", np.array([v["within_limits"] for v in f], bool)),
                **certified,
            },
            coords={
                "parent": names,
                "child": names,
                "controller": names,
                "state": list(STATE_NAMES),
                "input": list(self.input_names),
            },
            attrs={
                "input_policy": self.input_policy,
                "sstt_verified": self.sstt_verified,
                "sstt_pairs": self.sstt_pairs,
                "ttt_mean": self.ttt_mean,
                "sstt_certified_count": "not asked"
                if self.sstt_certified_count is None
                else self.sstt_certified_count,
            },
        )

    def plot(self, path_or_ax, *, title: str | None = None, overwrite: bool = False):
        """The TTT fraction as a heat map with a mark for each SSTT verdict: into a
        matplotlib ``Axes`` (returned), or written to a file path (PNG, or any suffix
        matplotlib writes; the path returned), as :func:`plot_trust_matrix`."""
        return plot_trust_matrix(self, path_or_ax, title=title, overwrite=overwrite)


def matrix_arguments(controllers, aircraft=None, x0=None, t_d_grid=None, *, input_policy: str = "check"):
    """:func:`trust_matrix`'s arguments checked, before any flight: ``(controllers, x0, t_d)``,
    the controllers on ``aircraft``'s model where one is given. At least two controllers, x0 in
    the envelope (outside it every flight stops at once: a matrix of zeros that says nothing),
    positive decision times, and at most :data:`MAX_MATRIX_SWITCHES` switches."""
    from ..model.paper_data import default_x0

    _policy(input_policy)
    if isinstance(controllers, Mapping):
        cs = dict(controllers)
    elif isinstance(controllers, Sequence) and not isinstance(controllers, (str, bytes)):
        cs = {controller_arg(c, f"controllers[{i}]").name: c for i, c in enumerate(controllers)}
    else:
        raise check.wrong("controllers", "a dict of name to Controller, or a list of them", controllers)
    for n, c in cs.items():
        controller_arg(c, f"controllers[{n!r}]")
    if len(cs) < 2:
        raise TrustUAVError("a trust matrix needs at least two controllers")
    names = list(cs)
    if aircraft is not None:
        aircraft_arg(aircraft)
        from ..model.linearize import linearize

        cs = {
            n: c
            if c.aircraft is aircraft
            else Controller(
                n, c.gain, linearize(aircraft, c.x_ref, c.u_ref), c.method, c.requested_poles, c.info
            )
            for n, c in cs.items()
        }
    ac = next(iter(cs.values())).aircraft
    x0 = default_x0(ac) if x0 is None else check.state_arg(x0, "x0")
    why = ac.envelope_violation(x0)
    if why is not None:
        raise ArgumentError(
            f"{check.name('x0')} = {np.asarray(x0).tolist()} is outside the envelope of aircraft "
            f"{ac.name!r}: {why}; give an initial state inside it",
            check.name("x0"),
        )
    t_ds = _times(DEFAULT_TD_GRID if t_d_grid is None else t_d_grid, "t_d_grid")
    n_switches = len(names) * (len(names) - 1) * (t_ds.size + 1)
    if n_switches > MAX_MATRIX_SWITCHES:
        raise TrustUAVError(
            f"a trust matrix of {len(names)} controllers at {t_ds.size} decision times flies "
            f"{n_switches:,} switches, more than the {MAX_MATRIX_SWITCHES:,} allowed; give fewer "
            "controllers or decision times"
        )
    return cs, x0, t_ds


def trust_matrix(
    controllers: Mapping[str, Controller] | Sequence[Controller],
    aircraft: Aircraft | None = None,
    x0=None,
    t_d_grid=None,
    *,
    horizon: float = HORIZON,
    tol: float = 1e-4,
    input_policy: str = "check",
    certificates=None,
) -> TrustMatrix:
    """The trust matrix of a set of controllers, row = parent, column = child.

    ``sstt[i][j]``: the switch i → j verifies from i's auxiliary equilibrium.
    ``ttt_fraction[i][j]``: the fraction of ``t_d_grid`` (default 1, 2, ..., 20 s) for which
    the switch i → j verifies with i flown from ``x0`` (default the paper's) until t_d.
    ``None`` on the diagonal. Verification as :func:`trustuav.analysis.trust.verify_switch`: the
    child converges to its own x_a within ``horizon``, A_G(x) is Hurwitz at every monitoring
    sample, and the inputs stay within the limits under ``input_policy``.

    With ``certificates`` (a mapping of names to a :class:`~trustuav.certify.Certificate`, a
    list of them, or a reason text where there is none, as
    :func:`~trustuav.certify.switch.proof_certificates` returns; or a sequence of
    Certificates, e.g. :func:`~trustuav.certify.switch.load_certificates`), each switch is
    also *certified* or not by the child's proof certificate valid under ``input_policy``
    (:func:`~trustuav.certify.switch.certificate_for`): certified when its flight verified
    and ended inside the certificate by the margin, 100 × the flights' solver tolerance
    (:func:`~trustuav.certify.switch.certify_final_states`). A switch that a flight refutes
    is never certified. A certificate about another x_a than the controller's (another
    library's FCM of the same name) is not used.

    Returns
    -------
    TrustMatrix
        With ``names``, ``sstt``, ``ttt_fraction``, ``t_d``, ``x0``, ``input_policy``,
        ``sstt_verified``, ``sstt_pairs``, ``ttt_mean`` and ``fcm`` (γ, the input at x_a and
        whether it is within the limits, per controller), and ``sstt_certified``,
        ``sstt_certified_code``, ``ttt_certified_fraction``, ``sstt_certified_count`` and
        ``certificates`` (None without ``certificates``); ``to_dict()`` is the JSON of
        ``trustuav library matrix --json``.
    """
    from ..analysis.equilibria import auxiliary_equilibrium

    cs, x0, t_ds = matrix_arguments(controllers, aircraft, x0, t_d_grid, input_policy=input_policy)
    names = list(cs)
    fcms = {n: auxiliary_equilibrium(c) for n, c in cs.items()}
    x_as = {n: f.state for n, f in fcms.items()}
    chosen = None if certificates is None else _chosen_certificates(certificates, names, x_as, input_policy)
    pairs = [(cs[a], cs[b]) for a in names for b in names if a != b]
    ss, ss_stop = _steady(pairs, horizon, tol, input_policy, x_as)
    tt_ok, tt_stop = _switches(pairs, x0, t_ds, horizon, tol, input_policy, x_as, with_stop=True)
    tt = tt_ok.mean(axis=1)
    n = len(names)
    sstt = [[None] * n for _ in range(n)]
    ttt = [[None] * n for _ in range(n)]
    k = 0
    for i in range(n):
        for j in range(n):
            if i != j:
                sstt[i][j], ttt[i][j] = bool(ss[k]), float(tt[k])
                k += 1
    cert_keys: dict = {}
    if chosen is not None:
        from ..certify.switch import CertCode, certify_final_states

        certs, summaries = chosen
        rtol, atol = CHECK_SOLVER.rtol, CHECK_SOLVER.atol  # the flights' tolerances (_settings)
        child = np.array([names.index(c.name) for _, c in pairs], int)
        ss_code = certify_final_states(ss, ss_stop, child, certs, rtol, atol)
        tt_code = certify_final_states(tt_ok, tt_stop, child[:, None], certs, rtol, atol)
        tt_cert = (tt_code == int(CertCode.CERTIFIED)).mean(axis=1)
        key = {int(c): c.key for c in CertCode}
        sc = [[None] * n for _ in range(n)]
        scode = [[None] * n for _ in range(n)]
        tc = [[None] * n for _ in range(n)]
        k = 0
        for i in range(n):
            for j in range(n):
                if i != j:
                    sc[i][j] = bool(ss_code[k] == int(CertCode.CERTIFIED))
                    scode[i][j] = key[int(ss_code[k])]
                    tc[i][j] = float(tt_cert[k])
                    k += 1
        cert_keys = {
            "sstt_certified": sc,
            "sstt_certified_code": scode,
            "ttt_certified_fraction": tc,
            "sstt_certified_count": int(np.sum(ss_code == int(CertCode.CERTIFIED))),
            "certificates": summaries,
        }
    return TrustMatrix(
        names=names,
        sstt=sstt,
        ttt_fraction=ttt,
        t_d=t_ds.tolist(),
        x0=np.asarray(x0, float).tolist(),
        input_policy=input_policy,
        sstt_verified=int(ss.sum()),
        sstt_pairs=len(pairs),
        ttt_mean=float(tt.mean()),
        fcm={
            nm: {"gamma": f.gamma, "input": f.input.tolist(), "within_limits": _within(f)}
            for nm, f in fcms.items()
        },
        input_names=list(cs[names[0]].aircraft.input_names),
        **cert_keys,
    )


def _chosen_certificates(certificates, names, x_as, input_policy) -> tuple[list, dict]:
    """Per controller (in ``names``' order) the proof certificate that holds under
    ``input_policy`` about its own x_a, or None; and the ``certificates`` entry of the
    :class:`TrustMatrix` (the certificate's summary, or the reason there is none)."""
    from ..certify.certificate import Certificate
    from ..certify.switch import certificate_for

    if isinstance(certificates, (str, bytes)) or not isinstance(certificates, (Mapping, Sequence)):
        raise check.wrong(
            "certificates",
            "a dict of names to Certificates (trustuav.certify.switch.proof_certificates()) or a list "
            "of Certificates (load_certificates())",
            certificates,
        )
    pool = certificates
    if isinstance(certificates, Mapping):
        pool = {}
        for name, v in certificates.items():
            vs = list(v) if isinstance(v, (list, tuple)) else [v]
            bad = [c for c in vs if not isinstance(c, (Certificate, str))]
            if bad:
                what = "a Certificate, a list of them or a reason text"
                raise check.wrong(f"certificates[{name!r}]", what, v)
            pool[name] = [c for c in vs if isinstance(c, Certificate)]
    else:
        bad = [c for c in certificates if not isinstance(c, Certificate)]
        if bad:
            raise check.wrong("certificates", "a list of Certificates", bad[0])
    certs, summaries = [], {}
    for nm in names:
        c = certificate_for(pool, nm, input_policy)
        why = None
        if c is not None and not np.allclose(np.asarray(c.center, float), x_as[nm], rtol=1e-9, atol=1e-9):
            why = (
                f"the proof certificate named {nm!r} is about x_a = {np.asarray(c.center).tolist()}, not "
                f"this controller's {np.asarray(x_as[nm]).tolist()} (another controller of the same name)"
            )
            c = None
        if c is None and why is None:
            given = certificates.get(nm) if isinstance(certificates, Mapping) else None
            if isinstance(given, str):
                why = f"no proof certificate: {given}"
            else:
                why = f"no proof certificate that holds under input policy '{input_policy}' was given"
        certs.append(c)
        summaries[nm] = (
            {"reason": why}
            if c is None
            else {
                "method": c.method,
                "guarantee": c.guarantee,
                "input_policy": c.input_policy,
                "level": float(c.level),
                "box_fraction": None if c.box_fraction is None else float(c.box_fraction),
            }
        )
    return certs, summaries


def _within(fcm) -> bool:
    ac = fcm.controller.aircraft
    return bool(np.all(ac.input_violation(fcm.input) == 0))


def plot_trust_matrix(
    matrix: TrustMatrix | Mapping, path, *, title: str | None = None, overwrite: bool = False
):
    """Draw a :class:`TrustMatrix` (or its dict; the keys ``names``, ``sstt``,
    ``ttt_fraction`` and, without ``title``, ``t_d``, ``sstt_verified``, ``sstt_pairs``) as a
    heat map of the TTT fraction, with a mark for each SSTT verdict; where the matrix holds
    ``sstt_certified`` (certificates were asked for), each cell also says "certified" or "not
    certified" and a certified cell is framed in crimson.

    ``path`` is a matplotlib ``Axes`` to draw into (returned) or a file to write (PNG, or any
    suffix matplotlib writes; refuses an existing one without ``overwrite``; returned).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.axes import Axes

    m = matrix.to_dict() if isinstance(matrix, TrustMatrix) else matrix
    if not isinstance(m, Mapping) or not {"names", "sstt", "ttt_fraction"} <= set(m):
        raise check.wrong("matrix", "a TrustMatrix or its dict (names, sstt, ttt_fraction)", matrix)
    if isinstance(path, Axes):
        _draw(path, m, title)
        return path
    from .._io import PLOT_SUFFIXES, atomic_path, check_output

    p = check_output(path, overwrite=overwrite, arg="--plot", suffixes=PLOT_SUFFIXES)
    n = len(m["names"])
    fig, ax = plt.subplots(figsize=(1.2 * n + 2.5, 1.0 * n + 1.8))
    _draw(ax, m, title)
    fig.tight_layout()
    with atomic_path(p, overwrite=overwrite) as tmp:
        fig.savefig(tmp, dpi=120, format=p.suffix.lstrip(".").lower() or "png")
    plt.close(fig)
    return p


def _draw(ax, matrix: Mapping, title: str | None) -> None:
    from matplotlib.patches import Rectangle

    names = matrix["names"]
    n = len(names)
    F = np.array([[np.nan if v is None else v for v in row] for row in matrix["ttt_fraction"]], float)
    im = ax.imshow(F, vmin=0.0, vmax=1.0, cmap="viridis")
    certified = matrix.get("sstt_certified")
    for i in range(n):
        for j in range(n):
            if i == j:
                ax.text(j, i, "—", ha="center", va="center", color="grey")
                continue
            s = matrix["sstt"][i][j]
            text = f"{F[i, j]:.2f}\n{'SSTT ✓' if s else 'SSTT ✗'}"
            if certified is not None:
                text += "\ncertified" if certified[i][j] else "\nnot certified"
            ax.text(
                j, i, text, ha="center", va="center",
                color="white" if F[i, j] < 0.6 else "black", fontsize=8 if certified is None else 7,
            )  # fmt: skip
            if certified is not None and certified[i][j]:
                ax.add_patch(
                    Rectangle((j - 0.46, i - 0.46), 0.92, 0.92, fill=False, edgecolor="#c2185b", linewidth=2)
                )
    ax.set_xticks(range(n), names, rotation=30, ha="right")
    ax.set_yticks(range(n), names)
    ax.set_xlabel("child")
    ax.set_ylabel("parent")
    cert = (
        ""
        if certified is None
        else f", certified {matrix.get('sstt_certified_count')}/{matrix['sstt_pairs']}"
    )
    ax.set_title(
        title
        or f"TTT fraction ({len(matrix['t_d'])} decision times), "
        f"SSTT {matrix['sstt_verified']}/{matrix['sstt_pairs']}{cert}"
    )
    ax.figure.colorbar(im, ax=ax, label="fraction of t_d verified")


# --------------------------------------------------------------------------- the spec
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class _Point(_Strict):
    x: list[float] = Field(min_length=4, max_length=4)
    u: list[float] = Field(min_length=2, max_length=2)


class _Member(_Strict):
    name: str
    gamma: float
    poles: str | None = None
    pole_region: str | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, n):
        if not n.strip() or not n.isprintable() or len(n) > 64:
            raise ValueError(f"names must be 1 to 64 printable characters, got {n!r}")
        return n

    @field_validator("gamma")
    @classmethod
    def _gamma(cls, g):
        if not abs(g) < 0.5:
            raise ValueError(
                f"gamma = {g:g} rad is outside the range the synthesis accepts (|gamma| < 0.5 rad); "
                "whether a gamma inside it can be flown is decided at build time (a trim sweep, then "
                "the search)"
            )
        return g


class _Spec(_Strict):
    reference: str | _Point = "paper"
    poles: str | None = None
    pole_region: str | None = None
    objective: str = "kappa"
    seed: int = Field(default=0, ge=0)
    multistart: int = Field(default=3, ge=1, le=64)
    passes: int = Field(default=3, ge=1, le=6)
    x0: list[float] | None = Field(default=None, min_length=4, max_length=4)
    fcm: list[_Member] = Field(min_length=1, max_length=MAX_MEMBERS - 1)

    @field_validator("reference")
    @classmethod
    def _ref(cls, r):
        if isinstance(r, str) and r != "paper":
            raise ValueError(f"reference must be 'paper' or a table with x and u, got {r!r}")
        return r

    @field_validator("objective")
    @classmethod
    def _obj(cls, o):
        if o not in ("kappa", "radius"):
            raise ValueError(f"objective must be 'kappa' or 'radius', got {o!r}")
        return o

    @field_validator("fcm")
    @classmethod
    def _unique(cls, ms):
        names = [m.name for m in ms]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"FCM names must be unique; {', '.join(repr(d) for d in dup)} repeats")
        return ms


_SPEC_EXAMPLE = "src/trustuav/data/fcm-library-spec.toml"


def load_spec(path=None) -> dict:
    """Read and check a library spec (the shipped one when ``path`` is None or ``"shipped"``).

    Unknown keys, duplicate names and a γ* outside |γ| < 0.5 rad are errors
    (:class:`LibrarySpecError`), naming the file and the key.
    """
    from .._io import read_toml

    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise check.wrong("path", "the path of a library spec (TOML), 'shipped' or None", path)
    p = spec_path() if path is None or str(path) == "shipped" else Path(path)
    raw = read_toml(p, "library spec", LibrarySpecError, "pass a TOML file like " + _SPEC_EXAMPLE)
    try:
        s = _Spec.model_validate(raw)
    except ValidationError as e:
        raise LibrarySpecError(schema_message(f"library spec {p}", e, _SPEC_EXAMPLE)) from None
    from ..controllers.poles import parse_poles
    from . import parse_pole_region

    for where, poles, region in [("", s.poles, s.pole_region)] + [
        (f"fcm {m.name!r}: ", m.poles, m.pole_region) for m in s.fcm
    ]:
        try:
            if poles is not None:
                parse_poles(poles)
            if region is not None:
                parse_pole_region(region)
        except TrustUAVError as e:
            raise LibrarySpecError(f"library spec {p}: {where}{e}") from None
    d = s.model_dump()
    d["source"] = str(p)
    return d


# --------------------------------------------------------------------------- building
@dataclass(frozen=True, eq=False)
class Library:
    """A built library: its members in spec order, each a :class:`~trustuav.synthesis.Synthesis`."""

    members: list
    spec: dict
    passes: int
    elapsed: float
    consistent: bool
    extra: dict = field(default_factory=dict)

    @property
    def controllers(self) -> dict:
        return {m.controller.name: m.controller for m in self.members}

    def table(self) -> list[dict]:
        return [_member_row(m) for m in self.members]


def _member_row(m) -> dict:
    f = m.fcm
    return {
        "name": m.controller.name,
        "gamma_target": m.gamma_target,
        "gamma": f.gamma,
        "gamma_error": f.gamma - m.gamma_target,
        "state": f.state.tolist(),
        "input": f.input.tolist(),
        "climb_rate": f.climb_rate,
        "fcm": f.fcm,
        "kappa": m.controller.kappa,
        "bauer_fike_radius": m.controller.bauer_fike_radius,
        "min_CT": m.min_CT,
        "within_limits": _within(f),
        "poles": [[float(p.real), float(p.imag)] for p in m.controller.poles],
    }


def build_library(spec=None, aircraft: Aircraft | None = None, *, progress=None, on_phase=None) -> Library:
    """Design every FCM of ``spec`` (a path, or :func:`load_spec`'s dict; default the shipped
    spec) with :func:`~trustuav.synthesis.synthesize`.

    Pass 1 covers each member's transients from x0; each later pass also from the other
    members' steady states of the pass before, warm-started at the last free parameters, until
    every member's steady state is covered by every other member (or ``passes`` run out).

    ``progress(pass, synthesis)`` is called after each member's design; ``on_phase(phase,
    done, total)`` as the work moves on (``phase`` in words, "pass 1 of 3: FCM 'climb' (2 of
    5): prescreening 256 draws", ``done`` of ``total`` steps of it or both None), as in
    :func:`~trustuav.synthesis.synthesize`. Neither changes the result.

    Raises
    ------
    LibrarySpecError
        When the first pass finds no design for a member, naming it and saying why, as
        :func:`~trustuav.synthesis.synthesize` does: "ruled out by a trim sweep: no steady flight at γ* ..."
        where a trim sweep of the envelope rules γ* out, else "not found by the search" with
        the nearest γ reached (no proof of absence).
    """
    from ..model.paper_data import default_x0
    from . import SynthesisError, reference_model, synthesize, transients

    if on_phase is not None and not callable(on_phase):
        raise check.wrong("on_phase", "a callable on_phase(phase, done, total) or None", on_phase)
    if progress is not None and not callable(progress):
        raise check.wrong("progress", "a callable progress(pass, synthesis) or None", progress)
    t_start = time.perf_counter()
    if spec is not None and not isinstance(spec, (dict, str, os.PathLike)):
        raise check.wrong("spec", "a spec (load_spec's dict), its path or None", spec)
    sp = spec if isinstance(spec, dict) else load_spec(spec)
    ac = aircraft or Aircraft.default()
    ref = sp["reference"]
    model = reference_model(ac, "paper" if ref == "paper" else (ref["x"], ref["u"]))
    x0 = default_x0(ac) if sp["x0"] is None else np.asarray(sp["x0"], float)
    members = sp["fcm"]
    at = {"pass": 1}

    def within(m):
        """``on_phase`` for member ``m``'s synthesis: its phases prefixed with the pass and FCM."""
        if on_phase is None:
            return None
        i = next(k for k, mm in enumerate(members) if mm is m)
        head = f"pass {at['pass']} of at most {sp['passes']}: FCM {m['name']!r} ({i + 1} of {len(members)})"
        return lambda phase, done, total: on_phase(f"{head}: {phase}", done, total)

    def one(m, starts, initial, multistart, v_pin=None):
        kw = dict(
            model=model,
            poles=m["poles"] or sp["poles"],
            pole_region=m["pole_region"] or sp["pole_region"],
            starts=starts,
            objective=sp["objective"],
            seed=sp["seed"],
            multistart=multistart,
            name=m["name"],
            initial=initial,
            airspeed_target=v_pin,
            on_phase=within(m),
        )
        try:
            return synthesize(ac, m["gamma"], **kw)
        except SynthesisError as e:
            if initial is not None and multistart == 0:
                return one(m, starts, initial, sp["multistart"], v_pin)
            raise LibrarySpecError(f"library spec {sp['source']}: fcm {m['name']!r}: {e}") from None

    res = []
    for m in members:
        r = one(m, x0[None], None, sp["multistart"])
        res.append(r)
        if progress:
            progress(1, r)
    passes, consistent = 1, len(members) == 1
    while not consistent and passes < sp["passes"]:
        passes += 1
        at["pass"] = passes
        states = [r.fcm.state for r in res]
        new = []
        for i, m in enumerate(members):
            starts = np.vstack([x0[None]] + [s[None] for j, s in enumerate(states) if j != i])
            try:
                # V_a pinned: x_a is then the trim at (V_a, γ*) and does not move between passes
                r = one(m, starts, [res[i].search["z"]], 0, float(res[i].fcm.state[0]))
            except LibrarySpecError:
                r = res[i]  # keep the last pass's design; the trust matrix tells whether it suffices
            new.append(r)
            if progress:
                progress(passes, r)
        shift = max(float(np.max(np.abs(a.fcm.state - b.fcm.state))) for a, b in zip(res, new))
        res = new
        # covered: every member's transients from the others' final steady states within limits
        states = [r.fcm.state for r in res]
        consistent = True
        if on_phase is not None:
            on_phase(
                f"pass {passes}: checking that every member covers the others' steady states", None, None
            )
        for i, r in enumerate(res):
            others = np.vstack([s[None] for j, s in enumerate(states) if j != i])
            _, _, U, _ = transients(r.controller, others)
            if np.nanmin(U[:, :, 0]) < ac.u_lower[0] or shift > 1e-3:
                consistent = False
    return Library(res, sp, passes, time.perf_counter() - t_start, consistent)


# --------------------------------------------------------------------------- files
def _floats(v) -> list[float]:
    return [float(x) for x in np.ravel(v)]


def library_text(lib: Library) -> str:
    """The library as a controller file with ``[controllers.NAME.fcm]`` tables (TOML written
    by ``tomli_w``, floats as their ``repr``: read back exactly), under a comment header."""
    import tomli_w

    ms = lib.members
    c0 = ms[0].controller
    header = [
        "# trustuav FCM library: u = u_ref - G (x - x_ref)",
        f"# states [V, alpha, theta, q], inputs [{', '.join(c0.aircraft.input_names)}]",
        f"# built by `trustuav library build` from {Path(lib.spec.get('source', 'a spec')).name}",
    ]
    data: dict = {"reference": {"x": _floats(c0.x_ref), "u": _floats(c0.u_ref)}, "controllers": {}}
    for m in ms:
        c = m.controller
        if not (np.array_equal(c.x_ref, c0.x_ref) and np.array_equal(c.u_ref, c0.u_ref)):
            raise ControllerFileError("all controllers in one library must share the reference point")
        f = m.fcm
        data["controllers"][c.name] = {
            "gain": [_floats(r) for r in c.gain],
            "poles": [format_pole(complex(p), exact=True) for p in c.requested_poles],
            "method": "lfc",
            "fcm": {
                "gamma_target": float(m.gamma_target),
                "gamma": float(f.gamma),
                "mode": str(f.fcm),
                "state": _floats(f.state),
                "input": _floats(f.input),
                "climb_rate": float(f.climb_rate),
                "kappa": float(c.kappa),
                "bauer_fike_radius": float(c.bauer_fike_radius),
                "min_CT": float(m.min_CT),
                "within_limits": _within(f),
                "poles": [[float(p.real), float(p.imag)] for p in c.poles],
                "free_parameters": _floats(m.search["z"]),
            },
        }
    return "\n".join(header) + "\n" + tomli_w.dumps(data)


def save_library(lib: Library, path, *, overwrite: bool = False) -> Path:
    """Write :func:`library_text` atomically; refuses an existing file without ``overwrite``."""
    from .._io import atomic_write_text, check_output

    p = check_output(path, overwrite=overwrite, arg="--out")
    return atomic_write_text(p, library_text(lib), overwrite=overwrite, arg="--out")


def load_library(path=None, aircraft: Aircraft | None = None) -> tuple[dict, dict]:
    """``(controllers, fcm tables)`` of a library file (default the shipped one). Both come
    from :func:`trustuav.controllers.files.load_controllers`, which checks each ``fcm`` table
    for unknown keys and types (:func:`~trustuav.controllers.files.check_fcm_table`): the same
    checks wherever a library file is loaded."""
    from ..controllers.files import load_controllers

    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise check.wrong("path", "the path of a library file, 'library' or None", path)
    p = library_path() if path is None or str(path) == "library" else Path(path)
    from .._io import read_toml

    cs = load_controllers(p, aircraft)  # has read and checked the file: the read below succeeds
    raw = read_toml(p, "library file", ControllerFileError, "pass 'library' or a library TOML file")
    fcms = {name: e["fcm"] for name, e in raw.get("controllers", {}).items() if e.get("fcm") is not None}
    return cs, fcms
