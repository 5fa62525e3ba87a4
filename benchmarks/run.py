"""Benchmarks: each measurement is against a baseline run in the same process, reported as a
ratio, because the machines are shared and absolute times are noise.

    make bench            (or: .venv/bin/python benchmarks/run.py)

1. Monitoring along a trajectory: trustuav's batched (vmap) evaluation of A_G(x), σmax(E)
   and the Krasovskii terms, against a Python loop over the samples calling the same jitted
   single-point Jacobian.
2. Closed-loop simulation: trustuav's diffrax solve (compiled once) against scipy's
   ``solve_ivp`` (DOP853) on the same jitted vector field, at the same tolerances, both
   checked to agree.
"""

from __future__ import annotations

import statistics
import time

import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import trustuav
from trustuav._closedloop import closed_loop_fns
from trustuav.monitor import lyapunov_matrix, monitor
from trustuav.simulate import closed_loop_vector_field, simulate


def _time(fn, repeat: int = 5) -> float:
    fn()  # warm-up / compile
    samples = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return statistics.median(samples)


def bench_monitor(ac, c, x0) -> None:
    traj = simulate(ac, c, x0, 20.0, dt=0.01)
    X = traj.states
    fns = closed_loop_fns(ac)
    G, xr, ur = (jnp.asarray(a) for a in (c.gain, c.x_ref, c.u_ref))
    P = lyapunov_matrix(c)

    def loop():
        out = []
        for x in X:
            J = np.asarray(fns.jacobian(G, xr, ur, jnp.asarray(x)))
            f = np.asarray(fns.f(G, xr, ur, jnp.asarray(x)))
            out.append((np.linalg.norm(J - c.A0, 2), 0.5 * f @ P @ f, 0.5 * f @ (J.T @ P + P @ J) @ f))
        return out

    t_loop = _time(loop, repeat=3)
    t_batch = _time(lambda: monitor(c, X, traj.time))
    ref = np.array([r[0] for r in loop()])
    assert np.allclose(monitor(c, X).sigma_max, ref, rtol=1e-10, atol=1e-12)
    print(
        f"monitor, {X.shape[0]} samples: batched {1e3 * t_batch:.1f} ms, Python loop {1e3 * t_loop:.1f} ms, "
        f"speed-up x{t_loop / t_batch:.1f}"
    )


def bench_simulate(ac, c, x0) -> None:
    rtol, atol = 1e-9, 1e-11
    grid = np.arange(0.0, 20.0 + 1e-9, 0.01)
    f = closed_loop_vector_field(ac, c)
    y0 = np.r_[x0, 0.0, 0.0]

    def diffrax_run():
        return simulate(ac, c, x0, 20.0, timepts=grid, rtol=rtol, atol=atol)

    def scipy_run():
        return solve_ivp(f, (0.0, 20.0), y0, method="DOP853", rtol=rtol, atol=atol, t_eval=grid)

    t_dx = _time(diffrax_run)
    t_sp = _time(scipy_run, repeat=3)
    err = np.abs(diffrax_run().states - scipy_run().y.T[:, :4]).max()
    print(
        f"simulate, 20 s at rtol {rtol:g}: diffrax {1e3 * t_dx:.1f} ms, scipy DOP853 {1e3 * t_sp:.1f} ms, "
        f"speed-up x{t_sp / t_dx:.1f} (max state difference {err:.1e})"
    )


def main() -> None:
    ac = trustuav.Aircraft.default()
    c = trustuav.paper_controllers(ac)["G3"]
    x0 = trustuav.paper_x0()
    bench_monitor(ac, c, x0)
    bench_simulate(ac, c, x0)


if __name__ == "__main__":
    main()
