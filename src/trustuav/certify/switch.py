"""Certified switches: a switch decided by a proof certificate of the child, not only by a flight.

A switch parent → child at t_d is **certified** when

1. the flight of the child from the switch state was verified (trustable: it converged, stayed
   in the envelope with A_G(x) Hurwitz and, under ``check``, within the input limits): a
   switch that a flight refutes is never certified; and
2. the child's flight entered the child's *proof* certificate within the horizon, by a
   margin: the whole box ``x ± δ``, ``δ = MARGIN_FACTOR · (atol + rtol·|x|)``, 100 times the
   solver's local error tolerance, lies inside the set. From there the certificate proves
   convergence for all time, where the flight alone showed it only until the horizon.

With a measurement box about the switch state (``x_box``), 2. is asked of every state of the
box: the reachable tube of the child from the box must enter the certificate
(:mod:`.reach`).

A certificate vouches for a policy: one proven under ``check`` (the commands within their
limits on the whole set) holds under every input policy, since inside it the commands never
reach a limit; one proven under ``ignore`` holds under ``ignore`` only.

The rule is here once; :func:`certify_verification` (``trust``, :func:`verify_switches`),
:func:`certify_final_states` (the sweep, the library's matrix) and the supervisor call it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, json_safe
from ..engine._status import _Code
from ..errors import ArgumentError, TrustUAVError
from .certificate import MARGIN_FACTOR, Certificate, inside_box, solver_margin

__all__ = [
    "MARGIN_FACTOR",
    "CertCode",
    "Certification",
    "certificate_for",
    "certify_final_states",
    "certify_transcription",
    "certify_verification",
    "certify_verifications",
    "inside_box",
    "load_certificates",
    "proof_certificates",
    "solver_margin",
]


class CertCode(_Code):
    """Why a switch is or is not certified (the first that applies wins)."""

    CERTIFIED = (
        0,
        "certified",
        "the child's flight entered the child's proof certificate (by the margin) within the horizon",
    )
    REFUTED = 1, "refuted", "the child's flight did not verify: a switch a flight refutes is never certified"
    NO_CERTIFICATE = 2, "no certificate", "the child has no proof certificate for this input policy"
    NOT_ENTERED = (
        3,
        "not entered",
        "the child's flight did not enter its proof certificate (by the margin) within the horizon",
    )
    TUBE_NOT_INSIDE = (
        4,
        "tube not inside",
        "the reachable tube from the measurement box did not enter the proof certificate within the horizon",
    )
    NOT_ASKED = 5, "not asked", "no certificates were given (--certify or --certificates)"
    BOX_REFUTED = (
        6,
        "box refuted",
        "a corner of the measurement box, flown by the child, fails (a flight refutes the box: no method can "
        "certify it under this input policy)",
    )


# --------------------------------------------------------------------------- which certificate
def certificates_arg(certificates, arg: str = "certificates"):
    """``certificates`` checked: a mapping of controller names to a Certificate, a list of them or
    a reason text (as :func:`proof_certificates` returns), or a sequence of Certificates (as
    :func:`load_certificates` returns)."""
    what = (
        "a mapping of controller names to Certificates (trustuav.proof_certificates()) or a list "
        "of Certificates (trustuav.load_certificates())"
    )
    if isinstance(certificates, Mapping):
        for k, v in certificates.items():
            items = v if isinstance(v, (list, tuple)) else [v]
            if not isinstance(k, str) or not all(isinstance(c, (Certificate, str)) for c in items):
                raise check.wrong(arg, what, certificates)
        return certificates
    if isinstance(certificates, (str, bytes)) or not isinstance(certificates, Sequence):
        raise check.wrong(arg, what, certificates)
    if not all(isinstance(c, Certificate) for c in certificates):
        raise check.wrong(arg, what, certificates)
    return certificates


def _vouches(cert: Certificate, input_policy: str) -> bool:
    return cert.guarantee == "proof" and (cert.input_policy == "check" or input_policy == "ignore")


def certificate_for(certificates, name: str, input_policy: str) -> Certificate | None:
    """The proof certificate of controller ``name`` that holds under ``input_policy`` (one proven
    under ``check`` holds under every policy), the larger of two by ``box_fraction``; None when
    there is none. ``certificates``: a mapping of names to a Certificate or a list of them, or a
    sequence of Certificates."""
    if certificates is None:
        return None
    if isinstance(certificates, Mapping):
        got = certificates.get(name)
        pool = [] if got is None else (list(got) if isinstance(got, (list, tuple)) else [got])
    else:
        pool = [c for c in certificates if c.fcm == name]
    pool = [c for c in pool if isinstance(c, Certificate) and c.fcm == name and _vouches(c, input_policy)]
    if not pool:
        return None
    return max(pool, key=lambda c: (c.input_policy == input_policy, c.box_fraction or 0.0))


# --------------------------------------------------------------------------- a switch's certification
@dataclass(frozen=True, eq=False, repr=False)
class Certification(ShortRepr):
    """Whether one switch is certified, and why (module docstring).

    Attributes
    ----------
    certified : bool
    code : str
        A :class:`CertCode` key (``"certified"``, ``"refuted"``, ``"no_certificate"``,
        ``"not_entered"``, ``"tube_not_inside"``, ``"not_asked"``).
    reason : str
        One sentence with the numbers.
    t_certified : float or None
        The first monitoring sample at which the child's flight (or, with ``x_box``, the tube)
        was inside the certificate by the margin, s.
    guarantee : str or None
        ``"proof"`` when certified: convergence for all time, on the model, up to floating-point
        rounding (docs/certificates.md).
    certificate : dict or None
        ``{"method", "input_policy", "level"}`` of the certificate used.
    margin : float
        :data:`MARGIN_FACTOR`.
    x_box : list or None
        The measurement box's half-widths, when the switch was certified from a box.
    """

    certified: bool
    code: str
    reason: str
    t_certified: float | None = None
    guarantee: str | None = None
    certificate: dict | None = None
    margin: float = MARGIN_FACTOR
    x_box: list | None = None
    tube: dict | None = None

    def to_dict(self) -> dict:
        return json_safe(
            {
                "certified": self.certified,
                "code": self.code,
                "reason": self.reason,
                "t_certified": self.t_certified,
                "guarantee": self.guarantee,
                "certificate": self.certificate,
                "margin": self.margin,
                "x_box": self.x_box,
                "tube": self.tube,
            }
        )


def _cert_summary(cert: Certificate) -> dict:
    return {"method": cert.method, "input_policy": cert.input_policy, "level": cert.level}


def x_box_arg(x_box) -> np.ndarray | None:
    """``x_box`` as 4 half-widths ≥ 0 (None or all zeros: a point state)."""
    if x_box is None:
        return None
    b = check.array(
        x_box, "x_box", (4,), what="4 half-widths [dV, dalpha, dtheta, dq] (m/s, rad, rad, rad/s)"
    )
    if not np.all(b >= 0):
        raise check.wrong("x_box", "4 half-widths ≥ 0 [dV, dalpha, dtheta, dq]", x_box)
    return None if not np.any(b > 0) else b


def certify_verification(
    verification,
    certificate: Certificate | None,
    *,
    rtol: float,
    atol: float,
    x_box=None,
    aircraft=None,
    child=None,
) -> Certification:
    """The :class:`Certification` of one flown switch (a :class:`~trustuav.Verification`) by the
    child's proof ``certificate`` (None: no certificate). ``rtol``, ``atol``: the tolerances the
    flight was flown with (the margin). ``x_box``: half-widths of a measurement box about the
    switch state; then the child's reachable tube from the box must enter the set (``aircraft``
    and ``child``, the child's Controller, are needed)."""
    v = verification
    x_box = x_box_arg(x_box)
    xb = None if x_box is None else x_box.tolist()
    if not v.verified:
        return Certification(
            False,
            CertCode.REFUTED.key,
            f"not certified: the flight refutes the switch (verdict {v.verdict.replace('_', ' ')})",
            x_box=xb,
        )
    if certificate is None:
        return Certification(
            False,
            CertCode.NO_CERTIFICATE.key,
            f"not certified: {v.child} has no proof certificate that holds under input policy "
            f"'{v.input_policy}'",
            x_box=xb,
        )
    summary = _cert_summary(certificate)
    traj = v.trajectory
    t = np.asarray(traj.time)
    X = np.asarray(traj.states)
    m = (t >= v.t_d) & np.all(np.isfinite(X), axis=1)
    t_c, X_c = t[m], X[m]
    inside = inside_box(certificate, X_c, solver_margin(X_c, rtol, atol)) if t_c.size else np.zeros(0, bool)
    if not inside.any():
        V_end = certificate.V(X_c[-1]) if t_c.size else float("nan")
        return Certification(
            False,
            CertCode.NOT_ENTERED.key,
            f"not certified: {v.child}'s flight did not enter its {certificate.method} certificate by the "
            f"margin within the horizon (V(x − x_a) = {V_end:.3g} at the end, level {certificate.level:.3g})",
            certificate=summary,
            x_box=xb,
        )
    k = int(np.argmax(inside))
    t_in = float(t_c[k])
    if x_box is None:
        return Certification(
            True,
            CertCode.CERTIFIED.key,
            f"certified: {v.child}'s flight entered its {certificate.method} proof certificate "
            f"{t_in - v.t_d:.3g} s after the switch (by {MARGIN_FACTOR:g}× the solver's tolerance), "
            "so it converges for all time (the certificate's proof, on the model)",
            t_certified=t_in,
            guarantee="proof",
            certificate=summary,
        )
    if aircraft is None or child is None:
        raise ArgumentError("certifying from a measurement box needs the aircraft and the child", "x_box")
    from .reach import tube_enters

    r = tube_enters(
        aircraft,
        child,
        certificate,
        np.asarray(v.x_dp, float),
        x_box,
        t0=v.t_d,
        horizon=v.horizon,
        input_policy=v.input_policy,
        rtol=rtol,
        atol=atol,
    )
    if not r.certified:
        from .reach import box_counterexamples

        refuted, why = box_counterexamples(
            aircraft, child, np.asarray(v.x_dp, float), x_box, input_policy=v.input_policy
        )
        code, text = (
            (CertCode.BOX_REFUTED, f"refuted, {why[0]}")
            if refuted[0]
            else (CertCode.TUBE_NOT_INSIDE, r.reason)
        )
        return Certification(
            False,
            code.key,
            f"not certified from the box ±{_box_text(x_box)}: {text}",
            certificate=summary,
            x_box=xb,
            tube=r.to_dict(),
        )
    return Certification(
        True,
        CertCode.CERTIFIED.key,
        f"certified from the box ±{_box_text(x_box)}: the child's reachable tube entered its "
        f"{certificate.method} proof certificate {r.t_enter - v.t_d:.3g} s after the switch",
        t_certified=float(r.t_enter),
        guarantee="proof",
        certificate=summary,
        x_box=xb,
        tube=r.to_dict(),
    )


def _box_text(x_box) -> str:
    return "[" + ", ".join(f"{b:g}" for b in x_box) + "]"


def certify_verifications(
    verifications: Sequence,
    children: Sequence,
    certificates,
    *,
    solver_options=None,
    x_box=None,
) -> list:
    """Each :class:`~trustuav.Verification` with its ``certification`` filled (module docstring).

    Parameters
    ----------
    verifications : sequence of Verification
        From :func:`trustuav.verify_switches` (or ``verify_switch``).
    children : sequence of Controller
        The switches' children, in the same order (as given to ``verify_switches``).
    certificates : mapping or sequence
        The children's certificates (:func:`certificates_arg`); only proof certificates valid
        under each switch's input policy certify (:func:`certificate_for`).
    solver_options : SolverOptions, optional
        The tolerances the switches were flown with (the margin; default
        :data:`~trustuav.DEFAULT_SOLVER`).
    x_box : array_like, shape (4,), optional
        Half-widths of a measurement box about each switch state (m/s, rad, rad, rad/s):
        certified only when the child's reachable tube from the whole box enters the set.

    Returns
    -------
    list of Verification
        Copies with ``certified`` and ``certification`` set.
    """
    from ..analysis.trust import Verification
    from ..controllers.controller import controller_arg
    from ..options import DEFAULT_SOLVER, SolverOptions

    if isinstance(verifications, (str, bytes, Mapping)) or not isinstance(verifications, Sequence):
        raise check.wrong(
            "verifications", "a sequence of Verifications (trustuav.verify_switches())", verifications
        )
    for i, v in enumerate(verifications):
        check.instance(v, f"verifications[{i}]", Verification, "a Verification (trustuav.verify_switches())")
    if isinstance(children, (str, bytes, Mapping)) or not isinstance(children, Sequence):
        raise check.wrong("children", "a sequence of Controllers, one per verification", children)
    if len(children) != len(verifications):
        raise ArgumentError(
            f"{check.name('children')} has {len(children)} entries for {len(verifications)} verifications",
            check.name("children"),
        )
    for i, (v, c) in enumerate(zip(verifications, children)):
        controller_arg(c, f"children[{i}]")
        if c.name != v.child:
            raise ArgumentError(
                f"{check.name('children')}[{i}] is {c.name}, but verification {i} switched to {v.child}",
                check.name("children"),
            )
    certificates_arg(certificates)
    if solver_options is not None:
        check.instance(solver_options, "solver_options", SolverOptions, "None or a trustuav.SolverOptions")
    x_box = x_box_arg(x_box)
    so = DEFAULT_SOLVER if solver_options is None else solver_options
    out = []
    for v, c in zip(verifications, children):
        cert = certificate_for(certificates, v.child, v.input_policy)
        cz = certify_verification(
            v, cert, rtol=so.rtol, atol=so.atol, x_box=x_box, aircraft=c.aircraft, child=c
        )
        out.append(replace(v, certified=cz.certified, certification=cz))
    return out


def certify_transcription(
    transcription, controllers: Mapping, certificates, *, solver_options=None, x_box=None
):
    """A :class:`~trustuav.Transcription` whose candidates' verifications carry their
    certification.

    Parameters
    ----------
    transcription : Transcription
        From :func:`trustuav.transcription`.
    controllers : mapping of str to Controller
        The controllers the transcription was given (its candidates among them).
    certificates : mapping or sequence
        As :func:`certify_verifications`.
    solver_options : SolverOptions, optional
        As :func:`certify_verifications`.
    x_box : array_like, shape (4,), optional
        As :func:`certify_verifications`.

    Returns
    -------
    Transcription
    """
    from ..analysis.trust import Transcription

    check.instance(
        transcription, "transcription", Transcription, "a Transcription (trustuav.transcription())"
    )
    if not isinstance(controllers, Mapping):
        raise check.wrong(
            "controllers", "a mapping of names to Controllers (the transcription's)", controllers
        )
    missing = [n for n in transcription.candidates if n not in controllers]
    if missing:
        raise ArgumentError(
            f"{check.name('controllers')} lacks the candidates {', '.join(missing)}",
            check.name("controllers"),
        )
    cands = transcription.candidates
    names = list(cands)
    vs = certify_verifications(
        [cands[n].verification for n in names],
        [controllers[n] for n in names],
        certificates,
        solver_options=solver_options,
        x_box=x_box,
    )
    new = {n: replace(cands[n], verification=v) for n, v in zip(names, vs)}
    return replace(transcription, candidates=new)


def certify_final_states(verified, x_stop, child_index, certificates: Sequence, rtol: float, atol: float):
    """Certification codes (int8, :class:`CertCode`) for many point-state switches at once (the
    sweep, the library's matrix): ``verified`` (...,) the flights' verdicts, ``x_stop`` (..., 4)
    where each child's flight ended, ``child_index`` (...,) into ``certificates``, one
    Certificate or None per child. A flight ends inside a proven invariant set when it entered
    it earlier, so its last state decides."""
    verified = np.asarray(verified, bool)
    X = np.asarray(x_stop, float)
    ci = np.broadcast_to(np.asarray(child_index, int), verified.shape)
    code = np.full(verified.shape, int(CertCode.NO_CERTIFICATE), np.int8)
    for j, cert in enumerate(certificates):
        sel = ci == j
        if cert is None or not sel.any():
            continue
        Xs = X[sel]
        finite = np.all(np.isfinite(Xs), axis=1)
        ins = np.zeros(Xs.shape[0], bool)
        if finite.any():
            ins[finite] = inside_box(cert, Xs[finite], solver_margin(Xs[finite], rtol, atol))
        code[sel] = np.where(ins, int(CertCode.CERTIFIED), int(CertCode.NOT_ENTERED))
    code = np.where(verified, code, int(CertCode.REFUTED)).astype(np.int8)
    return code


# --------------------------------------------------------------------------- where certificates come from
def load_certificates(path, controllers: Mapping | None = None) -> list[Certificate]:
    """The certificates in ``path``.

    Parameters
    ----------
    path : str or Path
        A ``certificates.json`` written by ``trustuav roa --out DIR``, or the folder ``DIR``.
    controllers : mapping of str to Controller, optional
        Restores the input-limit domains of statistical certificates.

    Returns
    -------
    list of Certificate
    """
    import os

    if not isinstance(path, (str, os.PathLike)):
        raise check.wrong("path", "the path of a certificates.json (or its folder)", path)
    if controllers is not None and not isinstance(controllers, Mapping):
        raise check.wrong("controllers", "None or a mapping of names to Controllers", controllers)
    p = Path(path)
    if p.is_dir():
        p = p / "certificates.json"
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TrustUAVError(
            f"no certificates at {p}: write them with trustuav roa --out DIR, then pass that DIR"
        ) from None
    except (OSError, ValueError) as e:
        raise TrustUAVError(f"{p} is not a certificates.json of trustuav roa: {e}") from None
    if isinstance(data, Mapping):
        data = [data]
    if not isinstance(data, list):
        raise TrustUAVError(f"{p} is not a certificates.json of trustuav roa (a list of certificates)")
    out = []
    for i, d in enumerate(data):
        try:
            c = None if controllers is None else controllers.get(d.get("fcm"))
            out.append(Certificate.from_dict(d, c))
        except (TrustUAVError, TypeError, ValueError, AttributeError) as e:
            raise TrustUAVError(f"{p}: entry {i} is not a certificate ({e})") from None
    return out


def proof_certificates(
    aircraft,
    controllers: Mapping,
    *,
    input_policy: str = "check",
    budget: float = 60.0,
    samples: int = 10_000,
    cache: bool = True,
    on_progress=None,
) -> dict:
    """A quadratic proof certificate per controller, computed (:func:`region_of_attraction`,
    method ``quadratic``) or read from the cache.

    Parameters
    ----------
    aircraft : Aircraft
    controllers : mapping of str to Controller
    input_policy : {"check", "saturate", "ignore"}
        The switches' policy: ``check`` and ``saturate`` ask for certificates proven under
        ``check`` (the commands within their limits on the whole set), ``ignore`` under ``ignore``.
    budget : float
        Seconds for each proof, s.
    samples : int
        States of each certificate's simulated basin (its ``basin_fraction``).
    cache : bool
        Read and write the cache directory.
    on_progress : callable, optional
        ``on_progress(name, k, n)`` before each controller.

    Returns
    -------
    dict
        Names to a Certificate, or to the reason text where none could be proven.
    """
    from ..controllers.controller import controller_arg
    from ..model.aircraft import aircraft_arg
    from ..options import INPUT_POLICIES
    from .roa import region_of_attraction

    aircraft_arg(aircraft)
    if not isinstance(controllers, Mapping):
        raise check.wrong("controllers", "a mapping of names to Controllers", controllers)
    for k, c in controllers.items():
        controller_arg(c, f"controllers[{k!r}]")
    check.choice(input_policy, "input_policy", INPUT_POLICIES)
    budget = check.positive(budget, "budget", " s")
    samples = check.integer(samples, "samples", lo=100, hi=10_000_000)
    cache = check.flag(cache, "cache")
    if on_progress is not None and not callable(on_progress):
        raise check.wrong("on_progress", "None or a callable on_progress(name, k, n)", on_progress)
    policy = "ignore" if input_policy == "ignore" else "check"
    out: dict = {}
    items = list(controllers.items())
    for k, (name, c) in enumerate(items):
        if on_progress is not None:
            on_progress(name, k, len(items))
        try:
            out[name] = region_of_attraction(
                aircraft,
                c,
                method="quadratic",
                input_policy=policy,
                samples=samples,
                budget=budget,
                cache=cache,
            )
        except TrustUAVError as e:
            out[name] = str(e)
    return out
