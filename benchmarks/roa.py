"""Regions of attraction: the goals of issue 16, measured.

For each of the paper's FCMs G1..G4 and each input policy (``ignore``, ``check``):

- the simulated basin: ``--samples`` states (default 10^5) uniform in the box about x_a
  (V ± 5 m/s, α ± 0.25 rad, θ ± 0.5 rad, q ± 2 rad/s; under ``check``, in the part of it where
  the commands are within their limits), each flown 60 s by the batched engine;
- the quadratic certificate (a proof; default budget 120 s), the sos one (a proof: a quartic V
  from SOS programming on a Taylor model, re-proved on the full model; same budget; only when
  asked with ``--method sos``), and the statistical one
  (ε = δ = 10^-3, N = 8007 draws inside the set, each flown 60 s);
- for each: ``basin_fraction`` (share of the basin's states inside the set), ``box_fraction``
  (the set's share of the box, Monte Carlo over 4·10^5 states), ``seconds`` (the certificate's
  computation, the basin's flights not included), the test's ``samples`` and ``failures``;
  for a proof, ``failures`` counts the basin's states inside the set that did not converge (it
  must be 0), and every proof set is checked again here: 200 states drawn uniformly inside it,
  flown 60 s, must all converge (``interior_check``).

Goals (docs/certificates.md): a proof covering ≥ 10 % of the basin, a statistical certificate
≥ 90 % at ε ≤ 10^-3, δ = 10^-3, ≤ 120 s per FCM for the proof methods on 2 cores. Nothing is
read from the cache (``cache=False``): every number is computed by this run; compiled programs
are reused.

    python benchmarks/roa.py --json                # all, JSON on stdout
    python benchmarks/roa.py --out roa.json        # and to a file
    python benchmarks/roa.py --fcm G3 --policy ignore --samples 20000
    python benchmarks/roa.py --method sos --out roa-sos.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from datetime import datetime, timezone

import numpy as np


def _interior_check(cert, controller, n=200, seed=12):
    """Fly n states uniform inside a proof set (quadratic: inside the ellipsoid; sos: by rejection
    from a box about the set in the coordinates of its quadratic start); how many converge (and
    keep their commands within the limits under check)."""
    from trustuav.certify.basin import fly_states

    if not cert.level > 0:
        return {"flown": 0, "converged": 0}
    rng = np.random.default_rng(seed)
    if cert.V_spec["kind"] == "quadratic":
        P = np.asarray(cert.V_spec["P"], float)
        L = np.linalg.cholesky(P / cert.level)
        g = rng.normal(size=(n, 4))
        g *= (rng.random((n, 1)) ** 0.25) / np.linalg.norm(g, axis=1, keepdims=True)
        X = cert.center + np.linalg.solve(L.T, g.T).T
    else:
        L = np.linalg.cholesky(np.asarray(cert.info["proof"]["quadratic_start"]["P"], float))
        R = np.sqrt(cert.level / cert.info["proof"]["v_lower_bound"])
        found = []
        for _ in range(50):
            Z = (2.0 * rng.random((200_000, 4)) - 1.0) * R
            Xc = cert.center + np.linalg.solve(L.T, Z.T).T
            found.append(Xc[cert.contains(Xc)])
            if sum(len(f) for f in found) >= n:
                break
        X = np.concatenate(found)[:n]
        n = len(X)
        if n == 0:
            return {"flown": 0, "converged": 0}
    conv, within, _ = fly_states(controller.aircraft, controller, X, 60.0)
    ok = within if cert.input_policy == "check" else conv
    return {"flown": n, "converged": int(ok.sum())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fcm", action="append", help="FCM name (repeat; default G1..G4)")
    ap.add_argument("--policy", action="append", choices=("ignore", "check"), help="input policy (repeat)")
    ap.add_argument(
        "--method", action="append", choices=("quadratic", "sos", "statistical"), help="method (repeat)"
    )
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--budget", type=float, default=120.0, help="seconds for a proof")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--out", help="write the results (JSON) here")
    args = ap.parse_args(argv)

    import trustuav as tu
    from trustuav.certify.basin import simulate_basin

    ac = tu.load_aircraft()
    cs = tu.paper_controllers(ac)
    names = args.fcm or ["G1", "G2", "G3", "G4"]
    policies = args.policy or ["ignore", "check"]
    methods = args.method or ["quadratic", "statistical"]
    rows = []
    t_all = time.perf_counter()

    def result():
        return {
            "benchmark": "roa",
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": {
                "cpus": os.cpu_count(),
                "platform": platform.platform(),
                "python": platform.python_version(),
            },
            "samples": args.samples,
            "budget": args.budget,
            "goals": {
                "proof_basin_fraction": 0.10,
                "statistical_basin_fraction": 0.90,
                "epsilon": 1e-3,
                "delta": 1e-3,
                "proof_seconds_per_fcm": 120.0,
            },
            "rows": rows,
            "total_seconds": time.perf_counter() - t_all,
        }

    def save():  # after every row, so that a run cut short keeps what it measured
        if args.out:
            with open(args.out, "w", encoding="utf-8") as fh:
                fh.write(json.dumps(result(), indent=1) + "\n")

    for policy in policies:
        for name in names:
            c = cs[name]
            t0 = time.perf_counter()
            basin = simulate_basin(ac, c, samples=args.samples, input_policy=policy, cache=False)
            b_s = time.perf_counter() - t0
            print(
                f"{name} {policy}: basin {int(basin.inside.sum())} of {basin.n} ({b_s:.1f} s)",
                file=sys.stderr,
            )
            for m in methods:
                t1 = time.perf_counter()
                try:
                    cert = tu.region_of_attraction(
                        ac,
                        c,
                        method=m,
                        input_policy=policy,
                        samples=args.samples,
                        budget=args.budget,
                        basin=basin,
                        cache=False,
                    )
                except tu.TrustUAVError as e:
                    rows.append({"fcm": name, "input_policy": policy, "method": m, "error": str(e)})
                    save()
                    print(f"  {m}: {e}", file=sys.stderr)
                    continue
                wall = time.perf_counter() - t1
                row = {
                    "fcm": name,
                    "input_policy": policy,
                    "method": m,
                    "guarantee": cert.guarantee,
                    "basin_fraction": cert.basin_fraction,
                    "box_fraction": cert.box_fraction,
                    "seconds": cert.seconds,
                    "wall_seconds": wall,
                    "level": cert.level,
                    "samples": cert.samples,
                    "failures": cert.failures,
                    "epsilon": cert.epsilon,
                    "delta": cert.delta,
                    "basin_states": basin.n,
                    "basin_inside": int(basin.inside.sum()),
                    "basin_box_fraction": basin.fraction,
                    "basin_seconds": b_s,
                }
                if m == "quadratic":
                    row["proof"] = {
                        k: cert.info["proof"][k]
                        for k in (
                            "boxes",
                            "counterexamples",
                            "budget_hit",
                            "local_radius",
                            "shape_seconds",
                            "proof_seconds",
                        )
                    }
                    row["interior_check"] = _interior_check(cert, c)
                elif m == "sos":
                    pr = cert.info["proof"]
                    row["proof"] = {
                        k: pr[k]
                        for k in (
                            "boxes",
                            "counterexamples",
                            "budget_hit",
                            "local_radius",
                            "taylor_level",
                            "over_claim",
                            "sos_iterations",
                            "sdp_solves",
                            "cut_calls",
                            "cut_counterexample_levels",
                            "quadratic_seconds",
                            "sos_seconds",
                            "proof_seconds",
                        )
                    }
                    row["interior_check"] = _interior_check(cert, c)
                else:
                    row["test"] = cert.info.get("test")
                rows.append(row)
                save()
                print(
                    f"  {m}: basin {100 * (cert.basin_fraction or 0):.2f} %, "
                    f"box {100 * cert.box_fraction:.4f} %, "
                    f"{cert.seconds:.1f} s, failures {cert.failures}/{cert.samples}",
                    file=sys.stderr,
                )
    text = json.dumps(result(), indent=1)
    save()
    if args.json:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
