"""Checks of proven regions of attraction against the engine's own flights, shared by
tests/test_certify.py and tests/test_study.py."""

from __future__ import annotations

import numpy as np

from trustuav.certify.basin import fly_states


def ellipsoid_states(P, level, xa, n, rng):
    """``n`` states uniform in ``{eᵀPe ≤ level}`` (a ball's points mapped by P^{-1/2})."""
    L = np.linalg.cholesky(P / level)
    g = rng.normal(size=(n, 4))
    g *= (rng.random((n, 1)) ** 0.25) / np.linalg.norm(g, axis=1, keepdims=True)
    return xa + np.linalg.solve(L.T, g.T).T


def check_proof_certificate(cert, controller, n=200):
    """A quadratic proof certificate holds when flown: no failure among the basin's states inside
    it, and ``n`` states drawn uniformly inside it all converge to x_a in 60 s (and, under
    ``check``, keep their commands within the limits)."""
    assert cert.guarantee == "proof" and cert.failures == 0 and cert.level > 0
    P = np.asarray(cert.V_spec["P"])
    X = ellipsoid_states(P, cert.level, cert.center, n, np.random.default_rng(12))
    assert cert.contains(X).all()
    converged, within, _ = fly_states(controller.aircraft, controller, X, 60.0)
    assert converged.all()
    if cert.input_policy == "check":
        assert within.all()
