"""The verdicts' independence of the sample count, and what deciding the checks between the
samples costs.

1. ``sweeps/paper.toml`` (11,340 switches) at its 51 samples per flight and at 40× as many
   (2,041): the number of cells whose verdict code differs (0 is the claim), and each run's time.
2. One batch of child flights (the paper's four controllers from perturbed switch states, 20 s,
   51 samples), flown by the engine's flight with the checks (the Jacobian test and the input
   limits as solver events, ``engine/_kernel._checked_flight``) and without (the samples
   alone), in interleaved rounds on this machine: the ratio of the medians.

Usage::

    .venv/bin/python benchmarks/dense_checks.py --json           # both, JSON on stdout
    .venv/bin/python benchmarks/dense_checks.py --quick --json   # the sweep's first V slice only

Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tomllib

ROOT = Path(__file__).resolve().parent.parent


def _log(*a):
    print(*a, file=sys.stderr, flush=True)


def sample_independence(quick: bool) -> dict:
    import xarray as xr

    from trustuav.sweep import parse_config, run_sweep
    from trustuav.sweep.config import plan

    raw = tomllib.loads((ROOT / "src/trustuav/data/sweep-paper.toml").read_text(encoding="utf-8"))
    if quick:
        raw["initial_conditions"]["V"] = 20.721
    out, seconds = {}, {}
    with tempfile.TemporaryDirectory() as d:
        for n in (raw["samples_per_flight"], 40 * (raw["samples_per_flight"] - 1) + 1):
            _log(f"sweep at {n} samples per flight …")
            t = time.perf_counter()
            run_sweep(
                plan(parse_config({**raw, "samples_per_flight": n}), base=d),
                Path(d) / f"{n}.nc",
                progress=False,
            )
            seconds[n] = time.perf_counter() - t
            with xr.open_dataset(Path(d) / f"{n}.nc") as ds:
                out[n] = ds.verdict.values.copy()
    (n1, a), (n2, b) = out.items()
    return {
        "switches": int(a.size),
        "samples": [n1, n2],
        "cells_differing": int(np.count_nonzero(a != b)),
        "seconds": [round(seconds[n1], 1), round(seconds[n2], 1)],
    }


def check_cost(rounds: int, batch: int) -> dict:
    import jax
    import jax.numpy as jnp

    import trustuav as tu
    from trustuav.engine._api import stack
    from trustuav.engine._kernel import _flight

    ac = tu.load_aircraft()
    cs = list(tu.paper_controllers(ac).values())
    rng = np.random.default_rng(0)
    x0 = tu.paper_x0()
    X = x0 + rng.uniform(-1, 1, (batch, 4)) * np.array([0.3, 0.02, 0.02, 0.2])
    G = stack([cs[i % len(cs)].gains for i in range(batch)])
    ts = 1.0 + 20.0 * jnp.linspace(0.0, 1.0, 51)
    inf = jnp.full(4, jnp.inf)
    Y = jnp.asarray(np.c_[X, np.zeros((batch, 2))])

    def make(checked):
        def one(g, y):
            c = jnp.ones(5) if checked else None
            fl = _flight(ac.params, g, y, 1.0, 21.0, ts, 1e-9, 1e-11, -inf, inf, 0.0, c, solver="tsit5",
                         max_steps=20_000)  # fmt: skip
            return fl.ys, fl.t_first

        return jax.jit(jax.vmap(one))

    progs = {"samples_only": make(False), "checked": make(True)}
    for p in progs.values():
        jax.block_until_ready(p(G, Y))  # compile
    times = {k: [] for k in progs}
    for r in range(rounds):
        for k, p in progs.items():
            t = time.perf_counter()
            jax.block_until_ready(p(G, Y))
            times[k].append(time.perf_counter() - t)
        _log(f"round {r + 1}/{rounds}: " + ", ".join(f"{k} {v[-1] * 1e3:.0f} ms" for k, v in times.items()))
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "batch": batch,
        "rounds": rounds,
        "median_ms": {k: round(v * 1e3, 1) for k, v in med.items()},
        "ratio_checked_to_samples_only": round(med["checked"] / med["samples_only"], 3),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the sweep's first V slice (1,620 switches)")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--batch", type=int, default=512)
    a = ap.parse_args(argv)
    res = {"cost": check_cost(a.rounds, a.batch), "sample_independence": sample_independence(a.quick)}
    print(json.dumps(res, indent=None if a.json else 2))
    return 0 if res["sample_independence"]["cells_differing"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
