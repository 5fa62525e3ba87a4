"""Certificates first: the supervisor's use of proof certificates (docs/supervisor.md,
*Certificates first*).

A decision whose state lies inside a candidate's **proof** certificate, by the margin of
:func:`~trustuav.certify.switch.inside_box` (the box ``x ± solver_margin(x, rtol, atol)``
wholly inside the set), is settled without a flight: the certificate proves that every state
of its set converges to the candidate's x_a for all time, in the envelope, with (under
``check``) the commands within the limits the certificate was proven for. The rule of which
certificate vouches for which input policy is :func:`~trustuav.certify.switch.certificate_for`
(one copy, in the certify layer); what this module adds is what the *supervisor's* setting
asks of a certificate before it may settle a switch:

- it is quadratic (the command range and the state range over an ellipsoid are exact, so the
  next two tests are proofs too);
- it is about this FCM's own x_a (the same aircraft and gain: a certificate of another
  aircraft's G4 is refused);
- the commands over its whole set lie within the supervisor's input limits, which may be
  tighter than the aircraft's the proof used: ``u = u(x_a) − G e`` is affine in
  ``e = x − x_a``, so over ``{eᵀPe ≤ c}`` command ``j`` ranges over
  ``u_j(x_a) ± √(c · g_jᵀ P⁻¹ g_j)``;
- the set lies within the supervisor's state bounds (``x_lower``, ``x_upper``):
  ``x_a,i ± √(c · (P⁻¹)_ii)``;
- the FCM set is nominal: with aircraft variants (an uncertainty box) or a wind, a nominal
  certificate covers neither, and the flights decide.

:class:`Certificates` checks this once per settings (memoised) and answers, per FCM, the
prepared certificate or the reason it cannot be used.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from ..certify.switch import (
    MARGIN_FACTOR,
    CertCode,
    Certification,
    certificate_for,
    certify_final_states,
    inside_box,
    load_certificates,
    solver_margin,
)
from ..certify.switch import certificates_arg as certificates_checked
from ..model.aircraft import STATE_NAMES
from .candidates import Verification

__all__ = ["Certificates", "Usable", "certificates_arg", "inside_box", "solver_margin"]


@dataclass(frozen=True, eq=False)
class Usable:
    """One FCM's certificate, checked for the supervisor's setting and prepared for a fast test.

    Attributes
    ----------
    name : str
    certificate : Certificate
        The certificate, its ``P`` held as an ndarray (the membership test does not convert it).
    u_range : ndarray, shape (2, 2)
        ``[lower, upper]`` of each command over the whole set (rows: the inputs).
    x_range : ndarray, shape (2, 4)
        ``[lower, upper]`` of each state over the whole set.
    summary : dict
        ``{"method", "input_policy", "level"}`` (as :class:`~trustuav.certify.switch.Certification` gives it).
    words : str
        ``"G4's quadratic proof certificate (check)"``.
    range_words : str
        The commands' range over the set, in words.
    """

    name: str
    certificate: object
    u_range: np.ndarray
    x_range: np.ndarray
    summary: dict
    words: str = ""
    range_words: str = ""


def certificates_arg(certificates, controllers=None):
    """``certificates`` as :func:`~trustuav.certify.switch.certificate_for` takes them: None, a
    mapping of names to a Certificate (or a list of them, or a reason text, as
    :func:`~trustuav.certify.switch.proof_certificates` gives), a sequence of Certificates, or
    the path of a ``certificates.json`` of ``trustuav roa`` (or its folder). Raises
    :class:`TrustUAVError` naming the problem otherwise."""
    if certificates is None:
        return None
    if isinstance(certificates, (str, os.PathLike)):
        return load_certificates(certificates, controllers)
    certificates_checked(certificates)
    return dict(certificates) if isinstance(certificates, Mapping) else list(certificates)


def _given(certificates, name: str) -> list:
    """Every Certificate given for ``name``, whatever its guarantee and policy."""
    from ..certify.certificate import Certificate

    if isinstance(certificates, Mapping):
        got = certificates.get(name)
        pool = [] if got is None else (list(got) if isinstance(got, (list, tuple)) else [got])
    else:
        pool = [c for c in certificates if getattr(c, "fcm", None) == name]
    return [c for c in pool if isinstance(c, Certificate) and c.fcm == name]


class Certificates:
    """The certificates given to one supervisor, checked against its FCM set (module docstring).

    Parameters
    ----------
    certificates : mapping or sequence
        As :func:`certificates_arg` returns them.
    fcms : FCMSet
    """

    def __init__(self, certificates, fcms):
        self.given = certificates
        self.fcms = fcms
        self._memo: tuple | None = None
        self.uncovered = self._not_covered()
        """Why no nominal certificate can settle (or certify) a switch of this FCM set (None: they can)."""

    def _not_covered(self) -> str | None:
        var = self.fcms.variants
        if var.count > 1:
            return (
                f"a nominal proof certificate does not cover the {var.count} aircraft variants of the "
                "uncertainty (each has its own dynamics and x_a): the flights decide"
            )
        w = var.wind
        if any(np.any(np.asarray(a, float) != 0) for a in (w.const, w.amp)):
            return "a proof certificate is proven without wind, and this mission has one: the flights decide"
        return None

    def table(self, settings) -> dict:
        """Per FCM name: its :class:`Usable` certificate, or the reason it has none (a str), for
        ``settings`` (its input policy and state bounds); memoised on the settings object."""
        if self._memo is not None and self._memo[0] is settings:
            return self._memo[1]
        out = {n: self._usable(n, settings) for n in self.fcms}
        self._memo = (settings, out)
        return out

    def _usable(self, name: str, settings):
        policy = settings.input_policy
        cert = certificate_for(self.given, name, policy)
        if cert is None:
            pool = _given(self.given, name)
            if not pool:
                return f"no certificate was given for {name}"
            kinds = ", ".join(sorted({f"{c.guarantee} under '{c.input_policy}'" for c in pool}))
            return (
                f"{name} has no proof certificate that holds under input policy '{policy}' (given: "
                f"{kinds}; a certificate proven under 'ignore' does not keep the commands within "
                "their limits, a statistical one is not a proof)"
            )
        if cert.V_spec.get("kind") != "quadratic":
            return (
                f"{name}'s certificate is {cert.V_spec.get('kind')}: the supervisor uses quadratic proof "
                "certificates, whose command and state ranges over the set it can bound exactly"
            )
        m = self.fcms[name]
        if m.problem:
            return f"{name} cannot be flown: {m.problem}"
        center = np.asarray(cert.center, float)
        if not np.allclose(center, m.state, rtol=1e-9, atol=1e-12):
            return (
                f"{name}'s certificate is about {np.round(center, 6).tolist()}, not this FCM's x_a "
                f"{np.round(m.state, 6).tolist()} (another aircraft or gain)"
            )
        P = np.asarray(cert.V_spec["P"], float)
        c = float(cert.level)
        if not (P.shape == (4, 4) and np.isfinite(c) and c > 0):
            return f"{name}'s certificate has no set (P of shape {P.shape}, level {c})"
        try:
            Pinv = np.linalg.inv(P)
        except np.linalg.LinAlgError:
            return f"{name}'s certificate has a singular P"
        ctl = m.controller
        G = np.asarray(ctl.gain, float)
        u0 = np.asarray(ctl.u_ref, float) - G @ (center - np.asarray(ctl.x_ref, float))
        du = np.sqrt(np.maximum(c * np.einsum("ji,ik,jk->j", G, Pinv, G), 0.0))
        u_range = np.stack([u0 - du, u0 + du], axis=1)
        dx = np.sqrt(np.maximum(c * np.diag(Pinv), 0.0))
        x_range = np.stack([center - dx, center + dx])
        lo, hi = np.asarray(self.fcms.u_lower, float), np.asarray(self.fcms.u_upper, float)
        names = self.fcms.aircraft.input_names
        for j in range(2):
            if u_range[j, 0] < lo[j] or u_range[j, 1] > hi[j]:
                return (
                    f"on {name}'s certificate's set {names[j]} ranges over [{u_range[j, 0]:.4g}, "
                    f"{u_range[j, 1]:.4g}], outside the limits [{lo[j]:g}, {hi[j]:g}]: the set does not "
                    "prove the commands within these limits"
                )
        xl, xu = np.asarray(settings.x_lower, float), np.asarray(settings.x_upper, float)
        if np.any(x_range[0] < xl) or np.any(x_range[1] > xu):
            i = int(np.argmax((x_range[0] < xl) | (x_range[1] > xu)))
            return (
                f"{name}'s certificate's set reaches {STATE_NAMES[i]} in "
                f"[{x_range[0, i]:.4g}, {x_range[1, i]:.4g}], outside the state bounds "
                f"[{xl[i]:g}, {xu[i]:g}]"
            )
        prepared = replace(cert, V_spec={**cert.V_spec, "P": P}, center=center)
        summary = {"method": cert.method, "input_policy": cert.input_policy, "level": c}
        words = f"{name}'s {cert.method} proof certificate ({cert.input_policy})"
        rng = self.fcms.aircraft.range_text(u_range[:, 0], u_range[:, 1])
        return Usable(name, prepared, u_range, x_range, summary, words, rng)


# --------------------------------------------------------------------------- the records
def _certification(certified: bool, code, reason: str, usable=None, t=None) -> dict:
    return Certification(
        certified,
        code.key,
        reason,
        t_certified=t,
        guarantee="proof" if certified else None,
        certificate=None if usable is None else usable.summary,
    ).to_dict()


def certified_check(usable: Usable, x, t: float, fcms):
    """The :class:`~trustuav.supervisor.candidates.Verification` of a switch that ``usable``'s
    certificate settles at ``(t, x)`` (``x`` inside it by the margin): nothing flown."""
    c = usable.certificate
    e = x - c.center
    v = float(e @ c.V_spec["P"] @ e)  # V(x − x_a), for the words (Certificate.V, without its checks)
    reason = (
        f"x is inside {usable.words} by {MARGIN_FACTOR:g}× the solver's tolerance "
        f"(V(x − x_a) = {v:.3g} ≤ level {c.level:.3g}): every state of the set converges to its x_a for "
        f"all time, in the envelope, {usable.range_words} over the whole set (a proof)"
    )
    cz = {
        "certified": True,
        "code": CertCode.CERTIFIED.key,
        "reason": "certified: " + reason,
        "t_certified": float(t),
        "guarantee": "proof",
        "certificate": usable.summary,
        "margin": MARGIN_FACTOR,
        "x_box": None,
        "tube": None,
    }  # Certification(...).to_dict(), its numbers already plain
    lo, hi = usable.u_range[:, 0], usable.u_range[:, 1]
    return Verification(
        verified=True,
        verdict="certified",
        reason=reason,
        final_distance=None,
        tail_distance=None,
        max_real_eig=None,
        u_range=[lo.tolist(), hi.tolist()],
        certified=True,
        certification=cz,
    )


def flight_certifications(certs: Certificates | None, settings, names, checks, x_stop) -> list:
    """The flown candidates' Verifications ``checks`` with ``certified`` and ``certification``
    filled (certificates given): certified when the flight verified and ended inside the
    candidate's usable certificate by the margin (:func:`~trustuav.certify.switch.certify_final_states`,
    nominal FCM sets only); ``x_stop`` (K, V, 4) where each flight ended."""
    if certs is None:
        return checks
    why = certs.uncovered
    table = None if why else certs.table(settings)
    out = []
    for i, (n, v) in enumerate(zip(names, checks)):
        u = None if table is None else table.get(n)
        if not v.verified:
            text = f"not certified: the flight refutes the switch ({v.reason})"
            cz = _certification(False, CertCode.REFUTED, text)
        elif why is not None:
            cz = _certification(False, CertCode.NO_CERTIFICATE, f"not certified: {why}")
        elif not isinstance(u, Usable):
            cz = _certification(False, CertCode.NO_CERTIFICATE, f"not certified: {u}")
        else:
            code = int(
                certify_final_states(
                    [True], x_stop[i, :1], [0], [u.certificate], settings.rtol, settings.atol
                )[0]
            )
            if code == CertCode.CERTIFIED:
                cz = _certification(
                    True,
                    CertCode.CERTIFIED,
                    f"certified: the flight verified and ended inside {u.words} by the margin, so "
                    "it converges for all time",
                    u,
                )
            else:
                cz = _certification(
                    False,
                    CertCode.NOT_ENTERED,
                    f"not certified: x is outside {u.words} and the flight did not end inside it "
                    "by the margin",
                    u,
                )
        out.append(replace(v, certified=bool(cz["certified"]), certification=cz))
    return out
