"""Switches certified from a measurement box by interval reachability (issue 16 §2).

Takes the verified switches of the paper's sweep (``trustuav sweep sweeps/paper.toml --out
paper.nc``), a random sample of them, and asks :func:`trustuav.certify.reach.tubes_enter`
whether the child's reachable tube from the box ``x_solo ± scale·x_box`` enters the child's
proof certificate (``check``) within the sweep's horizon. Writes JSON: per box scale the share
certified, the seconds per switch, why the others were not; and the tube's width against the
certificate's size.

    python benchmarks/reach.py --nc /tmp/reach/paper.nc --sample 500 --out reach.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nc", required=True, help="the paper sweep's dataset")
    ap.add_argument("--sample", type=int, default=500, help="verified switches drawn (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--box", default="0.05,0.002,0.002,0.01", help="dV,dalpha,dtheta,dq")
    ap.add_argument("--scales", default="1", help="box scale factors, comma-separated")
    ap.add_argument("--partitions", default="1,2,3", help="parts per axis tried in turn")
    ap.add_argument("--frame", default="variational")
    ap.add_argument("--inclusion", default="jacobian")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    import xarray as xr

    import trustuav as tu
    from trustuav.certify import reach
    from trustuav.certify.switch import proof_certificates

    ac = tu.load_aircraft()
    cs = tu.paper_controllers(ac)
    ds = xr.open_dataset(a.nc)
    cfg = json.loads(ds.attrs["config"])
    rtol, atol = cfg["tolerances"]["rtol"], cfg["tolerances"]["atol"]
    horizon = float(cfg["horizon"])
    t0 = time.perf_counter()
    certs = proof_certificates(ac, cs, input_policy="check", budget=60, samples=10_000)
    t_certs = time.perf_counter() - t0
    names = list(ds.controller.values)
    verdict = ds.verdict.values  # (sample, t_d, pair)
    s_i, k_i, p_i = np.nonzero(verdict == 0)
    n_verified = int(s_i.size)
    rng = np.random.default_rng(a.seed)
    pick = (
        np.arange(n_verified)
        if a.sample <= 0 or a.sample >= n_verified
        else rng.choice(n_verified, a.sample, False)
    )
    pick.sort()
    parent = ds.parent.values[p_i[pick]]
    child = ds.child.values[p_i[pick]]
    t_d = ds.t_d.values[k_i[pick]]
    X = np.stack(
        [ds.x_solo.values[s, k, names.index(str(pa))] for s, k, pa in zip(s_i[pick], k_i[pick], parent)]
    )
    box = np.asarray([float(v) for v in a.box.split(",")])
    parts = tuple(int(v) for v in a.partitions.split(","))
    out = {
        "dataset": a.nc,
        "verified_switches": n_verified,
        "sampled": int(pick.size),
        "sample": "all" if pick.size == n_verified else f"random, seed {a.seed}",
        "x_box": box.tolist(),
        "partitions": parts,
        "frame": a.frame,
        "inclusion": a.inclusion,
        "horizon": horizon,
        "rtol": rtol,
        "atol": atol,
        "certificates_seconds": t_certs,
        "certificates": {},
        "validated": False,
        "runs": [],
    }
    for n, c in certs.items():
        if isinstance(c, str):
            out["certificates"][n] = c
            continue
        P = np.asarray(c.V_spec["P"], float)
        out["certificates"][n] = {
            "level": c.level,
            "extent": np.sqrt(c.level * np.diag(np.linalg.inv(P))).tolist(),
            "inscribed_box_scale": float(np.sqrt(c.level) / (box @ np.sqrt(np.diag(P)))),
        }
    for scale in (float(v) for v in a.scales.split(",")):
        b = scale * box
        ok = np.zeros(pick.size, bool)
        t_in = np.full(pick.size, np.nan)
        boxes = np.zeros(pick.size, int)
        why = [""] * pick.size
        secs = 0.0
        for name in names:
            sel = np.nonzero(child == name)[0]
            if sel.size == 0 or isinstance(certs.get(name), str):
                for i in sel:
                    why[i] = "no certificate"
                continue
            t = time.perf_counter()
            o, te, bx, wy = reach.tubes_enter(
                ac,
                cs[name],
                certs[name],
                X[sel],
                b,
                t0=t_d[sel],
                horizon=horizon,
                input_policy="check",
                rtol=rtol,
                atol=atol,
                partitions=parts,
                frame=a.frame,
                inclusion=a.inclusion,
                details=True,
            )
            secs += time.perf_counter() - t
            ok[sel], t_in[sel], boxes[sel] = o, te, bx
            for i, w in zip(sel, wy):
                why[i] = w
        kinds = Counter(
            "certified"
            if o
            else "stopped (grew, non-finite or past the limits)"
            if "was stopped" in w
            else "envelope"
            if "envelope" in w
            else "input limits"
            if "limits" in w
            else "not entered by the horizon"
            if "horizon" in w
            else w
            for o, w in zip(ok, why)
        )
        run = {
            "scale": scale,
            "x_box": b.tolist(),
            "certified": int(ok.sum()),
            "share_certified": float(ok.mean()),
            "seconds": secs,
            "seconds_per_switch": secs / pick.size,
            "boxes_total": int(boxes.sum()),
            "why": dict(kinds),
            "by_child": {
                n: {"switches": int((child == n).sum()), "certified": int(ok[child == n].sum())}
                for n in names
            },
            "examples": [w for w in why if w][:3],
            "t_enter_after_switch_median": float(np.nanmedian(t_in - t_d)) if ok.any() else None,
        }
        out["runs"].append(run)
        print(json.dumps({k: v for k, v in run.items() if k != "examples"}), flush=True)
        with open(a.out, "w", encoding="utf-8") as f:  # after each scale: a long run keeps its part
            json.dump(out, f, indent=2, default=float)


if __name__ == "__main__":
    main()
