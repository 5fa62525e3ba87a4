"""Certified switches: the goals of issue 16 §2, measured.

1. ``sweeps/paper.toml`` (the paper's G1..G4, 315 initial conditions × 3 decision times × 12
   pairs = 11,340 switches, input policy ``check``) with quadratic proof certificates of the
   four children (``trustuav.proof_certificates``: budget ``--budget`` s, ``--samples`` basin
   states): the share of the verified switches that are also certified, point states. Goal:
   ≥ 95 %.
2. The same switches from the measurement box ``--x-box`` (default 0.05, 0.002, 0.002, 0.01:
   m/s, rad, rad, rad/s) about each switch state, by the children's reachable tubes
   (``certify/reach.py``), on ``--box-switches`` verified switches drawn at random (all when 0).
   Goal: ≥ 50 %.
3. The shipped FCM library's trust matrix with proof certificates: every verified SSTT switch
   certified (goal: all).

Certificates are computed (or read from the cache: say ``--no-cache`` to recompute them);
every share is computed by this run.

    python benchmarks/certified.py --json --out benchmarks/certified-results.json
    python benchmarks/certified.py --skip-library --box-switches 200
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "sweeps" / "paper.toml"))
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per proof certificate")
    ap.add_argument("--samples", type=int, default=10_000, help="basin states per certificate")
    ap.add_argument("--x-box", default="0.05,0.002,0.002,0.01")
    ap.add_argument(
        "--box-switches", type=int, default=0, help="verified switches tested from the box (0: all)"
    )
    ap.add_argument("--box-scales", default="1,0.1,0.01", help="factors of --x-box tried, comma-separated")
    ap.add_argument(
        "--input-policy",
        choices=("check", "ignore"),
        help="override the config's input policy (and the certificates')",
    )
    ap.add_argument("--skip-box", action="store_true")
    ap.add_argument("--skip-library", action="store_true")
    ap.add_argument("--no-cache", action="store_true", help="recompute the certificates")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out")
    args = ap.parse_args(argv)

    import trustuav as tu
    from trustuav.certify.switch import CertCode
    from trustuav.sweep.config import plan
    from trustuav.sweep.run import run_sweep

    result: dict = {
        "benchmark": "certified",
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "goals": {
            "point_certified_of_verified": 0.95,
            "box_certified_of_verified": 0.50,
            "library_sstt": 1.0,
        },
        "budget": args.budget,
        "samples": args.samples,
    }

    def save():
        if args.out:
            Path(args.out).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")

    config = args.config
    if args.input_policy:  # the same sweep under another policy
        import re

        text = Path(config).read_text(encoding="utf-8")
        text = re.sub(r"(?m)^input_policy\s*=.*$", f'input_policy = "{args.input_policy}"', text)
        tmpdir = tempfile.mkdtemp()
        config = str(Path(tmpdir) / "sweep.toml")
        Path(config).write_text(text, encoding="utf-8")
    p = plan(config)
    result["input_policy"] = p.config.input_policy
    t0 = time.perf_counter()
    _say(f"proof certificates of {', '.join(p.names)} (budget {args.budget:g} s each)")
    got = tu.proof_certificates(
        p.aircraft, p.controllers, input_policy=p.config.input_policy, budget=args.budget,
        samples=args.samples, cache=not args.no_cache,
        on_progress=lambda n, k, N: _say(f"  {n} ({k + 1}/{N})"),
    )  # fmt: skip
    certs = got  # reasons ride along: only Certificates certify
    result["certificates"] = {
        n: (
            v
            if isinstance(v, str)
            else {"level": v.level, "box_fraction": v.box_fraction, "seconds": v.seconds}
        )
        for n, v in got.items()
    }
    result["certificates_seconds"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t1 = time.perf_counter()
        _say(f"sweep {args.config}: {p.n_trajectories} switches")
        res = run_sweep(p, Path(tmp) / "paper.nc", progress=False, certificates=certs, force=True)
        ds = res.dataset()
    trust = ds["trustable"].values.astype(bool)
    code = ds["certification"].values
    n_ver, n_cert = int(trust.sum()), int(np.sum(code == int(CertCode.CERTIFIED)))
    result["point"] = {
        "switches": int(trust.size),
        "verified": n_ver,
        "certified": n_cert,
        "certified_of_verified": n_cert / n_ver if n_ver else None,
        "codes": {e.key: int(np.sum(code == int(e))) for e in CertCode},
        "certified_not_verified": int(np.sum((code == int(CertCode.CERTIFIED)) & ~trust)),
        "sweep_seconds": time.perf_counter() - t1,
    }
    _say(f"  point states: {n_cert} of {n_ver} verified switches certified")
    save()

    if not args.skip_box:
        from trustuav.certify.reach import box_counterexamples, tubes_enter

        box0 = np.array([float(v) for v in args.x_box.split(",")])
        idx = np.argwhere(code == int(CertCode.CERTIFIED))  # (sample, t_d, pair)
        rng = np.random.default_rng(0)
        if args.box_switches and idx.shape[0] > args.box_switches:
            idx = idx[rng.choice(idx.shape[0], args.box_switches, replace=False)]
        par = [p.names.index(str(v)) for v in ds["parent"].values]
        chi = [p.names.index(str(v)) for v in ds["child"].values]
        x_solo = ds["x_solo"].values
        policy = p.config.input_policy
        result["box_scales"] = []
        for scale in (float(v) for v in args.box_scales.split(",")):
            box = scale * box0
            ok_all, t_all, ref_all, kid_all = [], [], [], []
            t2 = time.perf_counter()
            for j in sorted(set(idx[:, 2].tolist())):
                for t in sorted(set(idx[idx[:, 2] == j, 1].tolist())):
                    sel = idx[(idx[:, 2] == j) & (idx[:, 1] == t)]
                    X = x_solo[sel[:, 0], t, par[j]]
                    child = p.names[chi[j]]
                    ok, t_in = tubes_enter(
                        p.aircraft, p.controllers[child], certs[child], X, box, t0=float(p.t_d[t]),
                        horizon=float(p.config.horizon), input_policy=policy,
                        rtol=p.config.tolerances.rtol, atol=p.config.tolerances.atol,
                    )  # fmt: skip
                    ok = np.asarray(ok, bool)
                    ref = np.zeros(ok.shape, bool)
                    ref[~ok], _ = box_counterexamples(
                        p.aircraft, p.controllers[child], X[~ok], box, input_policy=policy
                    )
                    ok_all.append(ok)
                    ref_all.append(ref)
                    kid_all += [child] * ok.size
                    t_all.append(np.asarray(t_in, float) - float(p.t_d[t]))
            ok = np.concatenate(ok_all) if ok_all else np.zeros(0, bool)
            ref = np.concatenate(ref_all) if ref_all else np.zeros(0, bool)
            kid = np.asarray(kid_all)
            dt = np.concatenate(t_all) if t_all else np.zeros(0)
            secs = time.perf_counter() - t2
            # the point-state share times the box share among the point-certified ones
            share_pc = float(ok.mean()) if ok.size else None
            row = {
                "scale": scale,
                "x_box": box.tolist(),
                "tested": int(ok.size),
                "of_point_certified": int(np.sum(code == int(CertCode.CERTIFIED))),
                "sampled": bool(args.box_switches and ok.size < n_cert),
                "certified": int(ok.sum()),
                "certified_share_of_tested": share_pc,
                "certified_of_verified": None if share_pc is None or not n_ver else share_pc * n_cert / n_ver,
                "box_refuted": int(ref.sum()),
                "box_refuted_share_of_tested": float(ref.mean()) if ref.size else None,
                "certified_share_of_not_refuted": float(ok.sum() / (~ref).sum()) if (~ref).any() else None,
                "undecided": int((~ok & ~ref).sum()),
                "by_child": {
                    n: {
                        "tested": int((kid == n).sum()),
                        "certified": int(ok[kid == n].sum()),
                        "box_refuted": int(ref[kid == n].sum()),
                    }
                    for n in p.names
                },
                "median_seconds_to_enter": float(np.median(dt[ok])) if ok.any() else None,
                "seconds": secs,
                "seconds_per_switch": secs / ok.size if ok.size else None,
            }
            result["box_scales"].append(row)
            if scale == 1.0:
                result["box"] = row
            _say(
                f"  from the box {box.tolist()}: {int(ok.sum())} of {ok.size} tested certified, "
                f"{int(ref.sum())} refuted by a corner's flight"
            )
            save()

    if not args.skip_library:
        from trustuav.synthesis.library import load_library, trust_matrix

        lcs, _ = load_library()
        t3 = time.perf_counter()
        _say(f"library: proof certificates of {len(lcs)} FCMs")
        lgot = tu.proof_certificates(
            next(iter(lcs.values())).aircraft, lcs, input_policy="check", budget=args.budget,
            samples=args.samples, cache=not args.no_cache,
            on_progress=lambda n, k, N: _say(f"  {n} ({k + 1}/{N})"),
        )  # fmt: skip
        m = trust_matrix(lcs, certificates=lgot)
        d = m.to_dict()
        ver = sum(bool(v) for row in d["sstt"] for v in row if v is not None)
        cer = sum(bool(v) for row in d["sstt_certified"] for v in row if v is not None)
        result["library"] = {
            "fcms": len(lcs),
            "no_certificate": {k: v for k, v in lgot.items() if isinstance(v, str)},
            "sstt_pairs": d["sstt_pairs"],
            "sstt_verified": ver,
            "sstt_certified": cer,
            "all_certified": cer == ver,
            "seconds": time.perf_counter() - t3,
        }
        _say(f"  library SSTT: {cer} of {ver} verified certified")
        save()
    result["total_seconds"] = time.perf_counter() - t0
    save()
    if args.json:
        print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
