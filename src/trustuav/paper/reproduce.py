"""``trustuav reproduce``: the paper's case study, side by side with the paper's numbers.

Writes into one directory:

- ``table1.json``, ``table1.md``: Table 1 alone (the format of ``trustuav aux --json``);
- ``results.json``: linearisation, controllers, Table 1, eq. 23, the paper's printed values
  under ``"paper"``, the comparison, and the list of figures (schema:
  ``data/results.schema.json``);
- ``answer.png``: the report's first picture, the switches at t_d by verdict and the criterion
  over the trust map (:mod:`.answer`);
- ``fig07.png`` ... ``fig12.png``: the paper's Figures 7-12 (docs/model.md#reproduction-tolerances);
- ``roa/roa_SET_NAME.png``: each FCM's region of attraction, V–α and θ–q slices through x_a
  with the simulated basin shaded and each certificate's boundary (:func:`roa_entries`);
- ``report.md`` and ``report.html`` (self-contained, figures embedded).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from .._io import atomic_path, publish_dir, recover_dir, remove_stale, staging_dir
from .._numerics import json_safe
from ..analysis.equilibria import auxiliary_equilibrium, classify_fcm
from ..analysis.monitor import monitor_trajectory
from ..analysis.simulate import simulate, simulate_many
from ..analysis.trust import (
    INPUT_POLICIES,
    choose_parent,
    criterion_windows,
    eq19,
    transcription,
    verify_switch,
    verify_switches,
)
from ..controllers.files import paper_controllers
from ..engine._cache import cache_key, module_files, section_dir
from ..errors import OutputError, TrustUAVError
from ..model.aircraft import INPUT_NAMES, Aircraft
from ..model.linearize import linearize
from ..model.paper_data import paper_reference, paper_values, paper_x0

__all__ = [
    "FIG10_INITIAL_CONDITIONS",
    "OUTPUT_FILES",
    "STEPS",
    "TOLERANCES",
    "compute",
    "render",
    "reproduce",
    "roa_entries",
    "save_roa_figure",
]

TOLERANCES = {
    "A_B": 1.5e-4,
    "poles": 0.01,
    "V": 0.002,
    "alpha": 0.0003,
    "theta": 0.0015,
    "gamma": 0.0015,
    "sigma_rel": 0.10,
}
"""Reproduction tolerances (docs/model.md#reproduction-tolerances; A and B as in the tests)."""

FIG10_INITIAL_CONDITIONS = {
    "x0_a": [21.021, 0.01, 0.01, 0.05],
    "x0_b": [21.021, 0.02, 0.0, 0.2],
    "x0_c": [21.021, 0.0, 0.05, 0.0],
}
"""Fig. 10's initial conditions (the paper gives none). Each lies in the stability
regions of G2, G3 and G4: all three converge from it (checked when reproducing)."""

FIG8_DECISIONS = (1.0, 3.0, 6.0, 10.0, 15.0)
FIG8_T_FINAL = 40.0
T_SIGMA = 10.0
T_D = 3.0
HORIZON = 30.0
CONVERGE_TOL = 1e-4
FIG11_CHILD = "G2"

FIGURES = ("fig07.png", "fig08.png", "fig09.png", "fig10.png", "fig11.png", "fig12.png")
ANSWER_FIGURE = "answer.png"
"""The report's first picture: the switches at t_d by verdict, and the criterion over the trust map."""
OUTPUT_FILES = (
    "results.json",
    "table1.json",
    "table1.md",
    ANSWER_FIGURE,
    *FIGURES,
    "report.md",
    "report.html",
)
SWEEP_DIR = "sweep"
"""The trust map's figures and summary.json go into this sub-folder of the output."""
TRUST_DIR = "trust"
"""The trust matrices' heat maps go into this sub-folder of the output."""
ROA_DIR = "roa"
"""The regions of attraction's V–α / θ–q slices go into this sub-folder of the output."""
EXTRA_DIRS = (SWEEP_DIR, TRUST_DIR, ROA_DIR)
ROA_SAMPLES = 20_000
"""States flown for each FCM's simulated basin in the report (a modest basin: ``trustuav roa``
flies 100,000 by default)."""
ROA_BUDGET = 30.0
"""Seconds each quadratic proof may take in the report."""
ROA_METHODS = ("quadratic",)
"""The report's methods: the proof (a statistical set too is `trustuav roa --method all`)."""


def _poles(ps) -> list[list[float]]:
    return [[float(complex(p).real), float(complex(p).imag)] for p in ps]


def _match_poles(paper: np.ndarray, ours: np.ndarray) -> float:
    """Largest distance from each printed pole to the nearest placed pole."""
    return float(max(np.min(np.abs(ours - p)) for p in paper))


def _entry(name: str, d: np.ndarray) -> str:
    i, j = np.unravel_index(np.argmax(d), d.shape)
    return f"{name}[{i},{j}]"


def _compare(results: dict, paper: dict) -> dict:
    """Ours against the paper's printed values, entry by entry.

    Only names present on both sides are compared; a name on one side only is listed under
    ``only_ours`` / ``only_paper`` and makes the comparison of that set "differs" (never a
    crash): an aircraft other than the shipped one may well give another parent.
    """
    tol = TOLERANCES
    A, B = np.asarray(results["linearization"]["A"]), np.asarray(results["linearization"]["B"])
    Ap, Bp = np.asarray(paper["linearization"]["A"]), np.asarray(paper["linearization"]["B"])
    dA, dB = np.abs(A - Ap), np.abs(B - Bp)
    cmp: dict = {
        "linearization": {
            "max_abs_diff_A": float(dA.max()),
            "max_abs_diff_B": float(dB.max()),
            "worst_entry": _entry("A", dA) if dA.max() >= dB.max() else _entry("B", dB),
            "tolerance": tol["A_B"],
            "within": bool(max(dA.max(), dB.max()) <= tol["A_B"]),
        },
        "poles": {},
        "table1": {},
        "eq23": {},
    }
    for n, c in results["controllers"].items():
        if n not in paper["controllers"]:
            continue
        ours = np.array([complex(*p) for p in c["poles"]])
        printed = np.array([complex(*p) for p in paper["controllers"][n]["poles"]])
        d = _match_poles(printed, ours)
        cmp["poles"][n] = {
            "max_abs_diff": d,
            "tolerance": tol["poles"],
            "within": bool(d <= tol["poles"]),
        }
    for n, row in results["table1"].items():
        if n not in paper["table1"]:
            continue
        p = paper["table1"][n]
        diffs = {
            "V": abs(row["state"][0] - p["state"][0]),
            "alpha": abs(row["state"][1] - p["state"][1]),
            "theta": abs(row["state"][2] - p["state"][2]),
            "gamma": abs(row["gamma"] - p["gamma"]),
        }
        cmp["table1"][n] = {
            "abs_diff": diffs,
            "within": {k: bool(v <= tol[k]) for k, v in diffs.items()},
            "paper_label_same": row["paper_label"] == p["paper_label"],
        }
    e, pe = results["eq23"], paper["eq23"]
    rel = {}
    for n, ps in pe["sigma_max"].items():
        s = e["sigma_max"].get(n)
        if s is not None and np.isfinite(s):
            rel[n] = abs(s - ps) / ps
    same_parent = e["parent"] == pe["parent"]
    ours_v, paper_v = e["verified"], pe["verified"]
    cmp["eq23"] = {
        "rel_diff": rel,
        "tolerance_rel": tol["sigma_rel"],
        "within": {n: bool(v <= tol["sigma_rel"]) for n, v in rel.items()},
        "same_parent": same_parent,
        "same_children": sorted(e["children"]) == sorted(pe["children"]),
        "children_only_ours": sorted(set(e["children"]) - set(pe["children"])),
        "children_only_paper": sorted(set(pe["children"]) - set(e["children"])),
        # A switch is the same only with the same parent; keyed by the paper's children.
        "same_verified": {
            n: bool(same_parent and n in ours_v and ours_v[n] == v) for n, v in paper_v.items()
        },
        "switches_only_ours": [f"{e['parent']}→{n}" for n in ours_v if not same_parent or n not in paper_v],
        "switches_only_paper": [f"{pe['parent']}→{n}" for n in paper_v if not same_parent or n not in ours_v],
    }
    return cmp


def _paper_section(pv: dict) -> dict:
    t1 = {}
    for n, row in pv["table1"].items():
        fcm, _ = classify_fcm(row["gamma"])
        t1[n] = {
            "state": row["state"],
            "gamma": row["gamma"],
            "fcm": fcm,
            "paper_label": row["paper_label"],
        }
    return {
        "linearization": {"A": pv["linear_model"]["A"], "B": pv["linear_model"]["B"]},
        "controllers": {
            n: {"gain": c["gain"], "poles": _poles(c["poles"]), "kappa": None}
            for n, c in pv["controllers"].items()
        },
        "table1": t1,
        "eq23": {
            "t_d": pv["eq23"]["t_d"],
            "sigma_max": pv["eq23"]["sigma_max"],
            "parent": pv["eq23"]["parent"],
            "children": pv["eq23"]["children"],
            # paper-values.toml: the paper reports both switches stable (Definition 5, Fig. 8)
            "verified": dict(pv["eq23"]["verified"]),
        },
        "fig07": dict(pv.get("fig07", {})),
        "fig09": dict(pv.get("fig09", {})),
        # None where the paper states no limit (inf in the TOML file, not valid JSON)
        "input_limits": {
            k: [float(b) if np.isfinite(b) else None for b in v]
            for k, v in pv.get("input_limits", {}).items()
        },
        "x0": list(pv["simulation"]["x0"]),
    }


# --------------------------------------------------------------------------- compute
class _Run:
    """What the steps share: the aircraft, the controllers, results.json as it grows, and the
    flights the figures are drawn from (kept out of results.json)."""

    def __init__(self, aircraft: Aircraft, roa: bool = True):
        self.ac = aircraft
        self.roa = roa
        self.pv = paper_values()
        self.x0 = paper_x0()
        self.cs = paper_controllers(aircraft)
        self.results: dict = {}
        self.art: dict = {}
        self.fcms: dict = {}


def _setup(run: _Run) -> dict:
    ac = run.ac
    return {
        "x0": run.x0.tolist(),
        "t_d": T_D,
        "t_sigma": T_SIGMA,
        "horizon": HORIZON,
        "fig8_decisions": list(FIG8_DECISIONS),
        "fig8_t_final": FIG8_T_FINAL,
        "fig10_initial_conditions": FIG10_INITIAL_CONDITIONS,
        "fig11_child": FIG11_CHILD,
        "input_limits": {n: [lo, hi] for n, lo, hi in zip(INPUT_NAMES, ac.input_lower, ac.input_upper)},
        "envelope": {"V": list(ac.V_range), "alpha": list(ac.alpha_range)},
        "input_policy": "check",
        "converge_tol": CONVERGE_TOL,
    }


def _step_model(run: _Run) -> None:
    model = linearize(run.ac, *paper_reference())
    run.results.update(
        linearization={
            "A": model.A.tolist(),
            "B": model.B.tolist(),
            "state": model.x_ref.tolist(),
            "input": model.u_ref.tolist(),
            "f_ref": model.f_ref.tolist(),
        },
        controllers={n: c.summary() for n, c in run.cs.items()},
        aircraft={"name": run.ac.name, "source": run.ac.source},
        setup=_setup(run),
    )


def _step_table1(run: _Run) -> None:
    run.fcms = {n: auxiliary_equilibrium(c) for n, c in run.cs.items()}
    run.results["table1"] = {n: f.to_dict() for n, f in run.fcms.items()}


def _step_eq23(run: _Run) -> None:
    cs, x0 = run.cs, run.x0
    eq_set = {n: cs[n] for n in run.pv["eq23"]["sigma_max"] if n in cs}
    tr = transcription(eq_set, x0, T_D, t_final=T_SIGMA, horizon=HORIZON, input_policy="check")
    # The other readings of the input limits need only the switches flown again, as one
    # batch each: the candidates' flights from x0 do not depend on the policy.
    names = list(tr.candidates)
    by_policy = {"check": {n: c.verification for n, c in tr.candidates.items()}}
    for pol in INPUT_POLICIES:
        if pol != "check" and names:
            vs = verify_switches(
                cs[tr.parent], [cs[n] for n in names], x0, T_D, horizon=HORIZON, input_policy=pol,
                child_fcms=[tr.fcms[n] for n in names],
            )  # fmt: skip
            by_policy[pol] = dict(zip(names, vs))
        elif pol != "check":
            by_policy[pol] = {}
    run.art["eq23"] = tr
    run.results["eq23"] = {
        "t_d": T_D,
        "sigma_max": tr.sigma_max,
        "parent": tr.parent,
        "children": tr.ttt_children,
        "verified": {n: c.verification.verified for n, c in tr.candidates.items()},
        "input_policy": "check",
        "reasons": {n: c.verification.reason for n, c in tr.candidates.items()},
        "sstt": {n: c.sstt for n, c in tr.candidates.items()},
        "sigma_parent_aux": tr.sigma_parent_aux,
        "windows": {n: c.windows for n, c in tr.candidates.items()},
        "verified_by_policy": {
            pol: {
                n: {"verified": v.verified, "reason": v.reason, "verdict": v.verdict} for n, v in vs.items()
            }
            for pol, vs in by_policy.items()
        },
        "candidates": {n: c.to_dict() for n, c in tr.candidates.items()},
    }


def _step_fig07(run: _Run) -> None:
    m7 = run.art["eq23"].monitors
    run.results["fig07"] = {
        "windows": {
            f"{a}<{b}": criterion_windows(m7[a].time, m7[a].sigma_max, m7[b].sigma_max)
            for a in m7
            for b in m7
            if a != b
        }
    }


def _step_fig08(run: _Run) -> None:
    tr, cs, x0 = run.art["eq23"], run.cs, run.x0
    parent = tr.parent
    run.art["fig08_parent"] = simulate(run.ac, cs[parent], x0, FIG8_T_FINAL, dt=0.05)
    kids = list(tr.candidates)
    switches = [(k, td) for k in kids for td in FIG8_DECISIONS]
    # One batch: the parent flown once, every child from the parent's state at each t_d.
    vs = verify_switches(
        cs[parent],
        [cs[k] for k, _ in switches],
        x0,
        [td for _, td in switches],
        horizon=[FIG8_T_FINAL - td for _, td in switches],
        input_policy="check",
        dt=0.05,
        child_fcms=[run.fcms[k] for k, _ in switches],
    ) if switches else []  # fmt: skip
    run.art["fig08_children"] = {
        k: [v.trajectory for (kk, _), v in zip(switches, vs) if kk == k] for k in kids
    }
    verdicts: dict = {}
    for (k, td), v in zip(switches, vs):
        verdicts.setdefault(k, {})[f"{td:g}"] = {"verified": v.verified, "reason": v.reason}
    run.results["fig08"] = {
        "parent": parent,
        "decision_times": list(FIG8_DECISIONS),
        "verdicts": verdicts,
        "all_converged": all(v.trajectory.completed for v in vs),
    }


def _step_fig09(run: _Run) -> None:
    set9 = {n: run.cs[n] for n in ("G2", "G3", "G4") if n in run.cs}
    tr9 = transcription(set9, run.x0, T_D, t_final=T_SIGMA, horizon=HORIZON, parent="G3")
    run.art["fig09"] = tr9
    windows = {n: c.windows for n, c in tr9.candidates.items()}
    run.results["fig09"] = {
        "sigma_max_at_t_d": tr9.sigma_max,
        "smallest_sigma_at_t_d": tr9.smallest_sigma,
        "parent": tr9.parent,
        "windows": windows,
        "windows_G3_parent": windows,
    }


def _step_fig10(run: _Run) -> None:
    set9 = [run.cs[n] for n in ("G2", "G3", "G4") if n in run.cs]
    labels = list(FIG10_INITIAL_CONDITIONS)
    grid = np.union1d(np.arange(0, T_SIGMA + 0.005, 0.01), [T_D])
    # Every (x0, controller) flight in one batch.
    flights = simulate_many(
        run.ac,
        [c for _ in labels for c in set9],
        [FIG10_INITIAL_CONDITIONS[lab] for lab in labels for _ in set9],
        T_SIGMA,
        timepts=grid,
    )
    panels, fig10 = {}, {}
    for i, label in enumerate(labels):
        xi = FIG10_INITIAL_CONDITIONS[label]
        trajs = dict(zip([c.name for c in set9], flights[i * len(set9) : (i + 1) * len(set9)]))
        mons = {n: monitor_trajectory(t) for n, t in trajs.items()}
        sig = {
            n: float(m.sigma_max[m.at(T_D)]) if trajs[n].t_end >= T_D else float("nan")
            for n, m in mons.items()
        }
        final = {n: float(m.sigma_max[-1]) for n, m in mons.items()}
        panels[f"{label} = {xi}"] = mons
        fig10[label] = {
            "x0": xi,
            "converged": {n: t.completed for n, t in trajs.items()},
            "sigma_max_at_t_d": sig,
            "smallest_sigma": choose_parent(sig),
            "steady_state_order": sorted(final, key=final.get),
        }
    run.art["fig10"] = panels
    run.results["fig10"] = fig10


def _step_fig11(run: _Run) -> None:
    cs = run.cs
    v11 = verify_switch(
        cs["G3"], cs[FIG11_CHILD], run.x0, T_D, horizon=T_SIGMA - T_D, child_fcm=run.fcms[FIG11_CHILD]
    )
    run.art["fig11"] = v11
    s9 = run.results["fig09"]["sigma_max_at_t_d"]
    run.results["fig11"] = {
        "parent": "G3",
        "child": FIG11_CHILD,
        "t_d": T_D,
        "verified": v11.verified,
        "reason": v11.reason,
        "verdict": v11.verdict,
        "ttt": bool(eq19(s9.get("G3", np.nan), s9.get(FIG11_CHILD, np.nan))),
        "CT_min": float(v11.trajectory.inputs[:, 0].min()),
        "input_range": {
            n: [float(v11.trajectory.inputs[:, j].min()), float(v11.trajectory.inputs[:, j].max())]
            for j, n in enumerate(INPUT_NAMES)
        },
    }


SWEEP_CONFIG = "sweep-paper.toml"
"""The trust map of the report: ``data/sweep-paper.toml``, which ``sweeps/paper.toml`` links to."""


def _step_sweep(run: _Run) -> None:
    """The shipped trust map (paper's four gains): its summary into results.json, its dataset
    for the figures. The result is kept in the cache directory under a key (:func:`_key`) of the
    configuration, the aircraft and the source of the sweep's code, so a second reproduction
    loads it."""
    from importlib import resources

    from ..sweep import plan, run_sweep, summarize
    from ..sweep.reporting import open_result

    if run.ac != Aircraft.default():
        run.results["sweep"] = None  # the shipped map is for the shipped aircraft
        return
    with resources.as_file(resources.files("trustuav") / "data" / SWEEP_CONFIG) as cfg:
        p = plan(cfg)
    key = _key(("trustuav.sweep",), p.config_hash, _aircraft_key(run.ac))
    store = section_dir("sweeps") / f"paper-{key}.nc"
    if not store.is_file():
        # computed under a name of this process's own and moved into place whole: two processes
        # that find no map at once (two test workers, two users of one cache) each compute it,
        # and neither removes the other's parts
        with atomic_path(store) as tmp:
            run_sweep(p, tmp, force=True, progress=False)
            shutil.rmtree(Path(f"{tmp}.parts"), ignore_errors=True)
    ds = open_result(store)
    summ = summarize(ds)
    run.art["sweep"] = ds
    run.art["sweep_store"] = store
    c = summ["confusion"]
    n_td = summ["n_t_d"]
    pairs = []
    for v in summ["pairs"].values():
        n = summ["n_samples"] * n_td - sum(v["verdicts"]["parent_not_reached"])
        pairs.append(
            {
                "parent": v["parent"],
                "child": v["child"],
                "n": int(n),
                "trustable_fraction": float(np.mean(v["trustable"])),
                "criterion_fraction": float(np.mean(v["qualifies"])),
            }
        )
    run.results["sweep"] = {
        "description": (
            f"The shipped trust map (`sweeps/paper.toml`): {summ['n_samples']} initial conditions around "
            f"the paper's x0 × {n_td} decision times × {summ['n_pairs']} ordered pairs of the paper's gains, "
            f"input policy '{summ['input_policy']}'; {summ['excluded_parent_not_reached']} switches whose "
            "parent left the envelope before t_d are left out. The criterion is the one that applies at "
            "t_d (TTT, or SSTT once the parent is at steady state)."
        ),
        "n_switches": int(c["tp"] + c["fp"] + c["fn"] + c["tn"]),
        "confusion": {k: int(c[k]) for k in ("tp", "fp", "fn", "tn")},
        "precision": c.get("precision"),
        "recall": c.get("recall"),
        "pairs": pairs,
        "summary": summ,
    }


def _key(computed_by: tuple[str, ...], *inputs: str) -> str:
    """The cache key of an entry computed by the modules ``computed_by`` from ``inputs``: the
    versions of the numerical stack, trustuav's version and the source of this module and of
    those modules with everything they import (:func:`trustuav.engine._cache.cache_key`)."""
    from .._version import __version__

    sources = (Path(__file__), *module_files(*computed_by))
    return cache_key(*sources, extra="|".join((__version__, *inputs)))


def _aircraft_key(ac: Aircraft) -> str:
    return json.dumps(ac.params[0].tolist()) + f"|{ac}"


def _cached_json(name: str, key: str, compute):
    """``compute()`` (a JSON-able dict), kept in the cache directory under ``name``-``key``."""
    d = section_dir("results")
    path = None if d is None else d / f"{name}-{key}.json"
    if path is not None and path.is_file():
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            pass
    value = json_safe(compute())
    if path is not None:
        try:
            with atomic_path(path) as tmp:
                tmp.write_text(json.dumps(value), encoding="utf-8")
        except OutputError:
            pass  # an unwritable cache only costs the computation next time
    return value


def _step_trust_matrices(run: _Run) -> None:
    """The trust matrices (SSTT verdict and TTT fraction for every ordered pair, input limits
    enforced) of the paper's gains and of the designed FCM library, on the shipped aircraft."""
    from ..controllers.files import load_controllers
    from ..synthesis.library import trust_matrix

    if run.ac != Aircraft.default():
        run.results["trust_matrices"] = None  # the library is designed for the shipped aircraft
        return
    sets = {"paper": run.cs, "library": load_controllers("library", run.ac)}
    out = {}
    for name, cs in sets.items():
        gains = json.dumps({n: [c.gain.tolist(), c.x_ref.tolist(), c.u_ref.tolist()] for n, c in cs.items()})
        x0 = json.dumps(np.asarray(run.x0, dtype=float).tolist())
        key = _key(("trustuav.synthesis.library",), gains, x0, _aircraft_key(run.ac))
        m = _cached_json(f"trust-{name}", key, lambda cs=cs: trust_matrix(cs, run.ac, run.x0).to_dict())
        out[name] = {
            k: m[k] for k in ("names", "sstt", "ttt_fraction", "t_d", "input_policy", "ttt_mean") if k in m
        }
        out[name]["sstt_verified"] = m.get("sstt_verified")
        out[name]["figure"] = f"{TRUST_DIR}/trust_{name}.png"
    run.results["trust_matrices"] = out


def roa_entries(
    aircraft: Aircraft, controllers: dict, *, samples: int = ROA_SAMPLES, budget: float = ROA_BUDGET
):
    """Regions of attraction of each controller about its x_a, input limits enforced
    (``check``): a certificate by each of :data:`ROA_METHODS` (the quadratic proof), measured
    against a basin of ``samples`` flown states, and the V–α / θ–q slices through x_a
    (:func:`~trustuav.certify.figures.slice_basins`). Everything is cached
    (:func:`~trustuav.certify.region_of_attraction`, the basin, the slices).

    Returns ``(entries, artefacts)``: per controller ``{"certificates": [{method, guarantee,
    level, basin_fraction, box_fraction, samples, failures, epsilon, delta, seconds}],
    "missing": {method: reason}}``, and per controller ``(certificates, slices)`` to draw."""
    from ..certify.basin import simulate_basin
    from ..certify.figures import slice_basins
    from ..certify.roa import region_of_attraction

    entries, art = {}, {}
    for name, c in controllers.items():
        certs, missing = [], {}
        basin = None
        try:
            basin = simulate_basin(aircraft, c, samples=samples, input_policy="check")
        except TrustUAVError as e:
            missing = {m: f"the basin could not be flown: {e}" for m in ROA_METHODS}
        for m in ROA_METHODS if basin is not None else ():
            try:
                certs.append(
                    region_of_attraction(
                        aircraft,
                        c,
                        method=m,
                        input_policy="check",
                        samples=samples,
                        budget=budget,
                        basin=basin,
                    )
                )
            except TrustUAVError as e:
                missing[m] = str(e)
        slices = None
        if basin is not None:
            slices = slice_basins(aircraft, c, basin.center, basin.box, "check")
        entries[name] = {
            "x_a": None if basin is None else np.asarray(basin.center, float).tolist(),
            "certificates": [
                {
                    "method": k.method,
                    "guarantee": k.guarantee,
                    "level": float(k.level),
                    "basin_fraction": k.basin_fraction,
                    "box_fraction": k.box_fraction,
                    "samples": int(k.samples),
                    "failures": int(k.failures),
                    "epsilon": k.epsilon,
                    "delta": k.delta,
                    "seconds": float(k.seconds),
                }
                for k in certs
            ],
            "missing": missing,
        }
        art[name] = (certs, slices)
    return entries, art


def save_roa_figure(certificates, slices, path, *, title: str) -> None:
    """Draw one controller's certificates over its basin's slices (what :func:`roa_entries`
    returns per controller; :func:`~trustuav.certify.figures.roa_figure`) into the PNG ``path``."""
    import matplotlib.pyplot as plt

    from ..certify.figures import roa_figure

    fig = roa_figure(certificates, slices=slices, title=title)
    try:
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)


def _step_roa(run: _Run) -> None:
    """Regions of attraction of the paper's G1..G4 (:func:`roa_entries`); none when the run
    leaves them out (``roa=False``: the report then has no such section)."""
    if not run.roa:
        run.results["regions_of_attraction"] = {
            "input_policy": "check",
            "samples": ROA_SAMPLES,
            "budget_s": ROA_BUDGET,
            "methods": list(ROA_METHODS),
            "sets": {},
            "left_out": "reproduce(roa=False) / trustuav reproduce --no-roa",
        }
        run.art["roa"] = {}
        return
    sets = {"paper": run.cs}  # the library's: trustuav roa --controllers library (minutes more)
    out, art = {}, {}
    for set_name, cs in sets.items():
        entries, pics = roa_entries(run.ac, cs)
        for name, e in entries.items():
            e["figure"] = f"{ROA_DIR}/roa_{set_name}_{name}.png" if pics[name][1] is not None else None
        out[set_name], art[set_name] = entries, pics
    run.results["regions_of_attraction"] = {
        "input_policy": "check",
        "samples": ROA_SAMPLES,
        "budget_s": ROA_BUDGET,
        "methods": list(ROA_METHODS),
        "sets": out,
    }
    run.art["roa"] = art


def _step_compare(run: _Run) -> None:
    r = run.results
    r["paper"] = _paper_section(run.pv)
    r["comparison"] = _compare(r, r["paper"])
    r["tolerances"] = TOLERANCES
    r["figures"] = list(FIGURES)
    r["files"] = list(OUTPUT_FILES)


STEPS = (
    ("linearise and load G1..G4", _step_model),
    ("auxiliary equilibria (Table 1)", _step_table1),
    ("eq. 23 transcription at t_d = 3 s", _step_eq23),
    ("Fig. 7 criterion windows", _step_fig07),
    ("Fig. 8 flight paths (one batch)", _step_fig08),
    ("Fig. 9", _step_fig09),
    ("Fig. 10 (one batch)", _step_fig10),
    ("Figs. 11-12", _step_fig11),
    ("trust map (sweeps/paper.toml)", _step_sweep),
    ("trust matrices (paper's gains, FCM library)", _step_trust_matrices),
    ("regions of attraction (G1..G4)", _step_roa),
    ("comparison with the paper", _step_compare),
)
"""The reproduction as a list of pure computing steps, in order."""


def compute(aircraft: Aircraft | None = None, on_step=None, *, roa: bool = True) -> tuple[dict, dict]:
    """Run every step of :data:`STEPS`; returns ``(results, artefacts)``, the content of
    results.json and the flights the figures are drawn from.

    Parameters
    ----------
    aircraft : Aircraft, optional
        Defaults to the shipped reconstructed Langelaan MAV.
    on_step : callable, optional
        Called as ``on_step(i, n, description)`` before step ``i`` of ``n``.
    roa : bool
        Compute the regions of attraction of G1..G4 (about a minute cold, the interval programs'
        compilation apart); without them the report has no such section.
    """
    run = _Run(aircraft or Aircraft.default(), roa)
    for i, (what, step) in enumerate(STEPS):
        if on_step is not None:
            on_step(i, len(STEPS) + 1, what)
        step(run)
    return run.results, run.art


# --------------------------------------------------------------------------- render
def render(results: dict, art: dict, out: Path) -> None:
    """Draw the figures and write every output file of ``results`` into the folder ``out``."""
    import matplotlib

    matplotlib.use("Agg")  # files only, whatever the session's backend
    from ..analysis import figures

    def save(fig, name: str) -> None:
        fig.savefig(out / name, dpi=130)
        figures.plt.close(fig)

    _paper_figures(results, art, figures, save)
    _further_figures(results, art, out)
    from .answer import answer_figure

    results["answer_figure"] = ANSWER_FIGURE
    save(answer_figure(results), ANSWER_FIGURE)
    _write_files(results, out)


def _paper_figures(results: dict, art: dict, figures, save) -> None:
    """Figures 7-12 of the paper, each handed to ``save(fig, name)``."""
    e = results["eq23"]
    names7 = figures.colour_key(art["eq23"].monitors)
    save(
        figures.sigma_plot(
            art["eq23"].monitors,
            t_d=e["t_d"],
            title=f"Fig. 7: transcription criterion, σmax(E) from x0 ({names7})",
        ),
        "fig07.png",
    )
    parent = results["fig08"]["parent"]
    save(
        figures.flight_paths(
            art["fig08_parent"],
            art["fig08_children"],
            title=f"Fig. 8: child FCMs branching from parent {parent} at decision points (from x0)",
        ),
        "fig08.png",
    )
    names9 = figures.colour_key(art["fig09"].monitors)
    save(
        figures.sigma_plot(
            art["fig09"].monitors,
            t_d=e["t_d"],
            title=f"Fig. 9: controller options, σmax(E) from x0 ({names9})",
        ),
        "fig09.png",
    )
    save(
        figures.sigma_panels(
            art["fig10"], t_d=e["t_d"], title="Fig. 10: initial conditions influencing transcriptions"
        ),
        "fig10.png",
    )
    f11, v11 = results["fig11"], art["fig11"]
    lim = results["setup"]["input_limits"]["CT"]
    switch = f"{f11['parent']} → {f11['child']} at t_d = {f11['t_d']:g} s"
    save(
        figures.control_transcription(
            v11.trajectory,
            input_index=0,
            t_d=f11["t_d"],
            limits=tuple(lim),
            title=f"Fig. 11: control transcription, thrust coefficient ({switch})",
            ylabel="thrust coefficient C_T (–)",
        ),
        "fig11.png",
    )
    save(
        figures.control_transcription(
            v11.trajectory,
            input_index=1,
            t_d=f11["t_d"],
            title=f"Fig. 12: control transcription, elevator ({switch})",
            ylabel="elevator δe (deg)",
            scale=180.0 / np.pi,
        ),
        "fig12.png",
    )


def _further_figures(results: dict, art: dict, out: Path) -> None:
    """The trust map's figures and the trust matrices' (where they were computed); the paths of
    the trust map's go into ``results``."""
    if art.get("sweep") is not None:
        figs = _sweep_figures(art["sweep"], art.get("sweep_store"), out / SWEEP_DIR)
        results["sweep"]["figures"] = [f"{SWEEP_DIR}/{f}" for f in figs]
        if (out / SWEEP_DIR / "explorer.html").is_file():
            results["sweep"]["explorer"] = f"{SWEEP_DIR}/explorer.html"
    if results.get("trust_matrices"):
        from ..synthesis.library import plot_trust_matrix

        (out / TRUST_DIR).mkdir(exist_ok=True)
        for name, m in results["trust_matrices"].items():
            plot_trust_matrix(
                m, out / m["figure"], title=f"Trust matrix: {name} (row = parent, column = child)"
            )
    roa = results.get("regions_of_attraction")
    if roa and art.get("roa"):
        (out / ROA_DIR).mkdir(exist_ok=True)
        for set_name, entries in roa["sets"].items():
            for name, e in entries.items():
                certs, slices = art["roa"][set_name][name]
                if e.get("figure") is None:
                    continue
                save_roa_figure(
                    certs,
                    slices,
                    out / e["figure"],
                    title=f"{name} ({set_name}): basin ({roa['samples']} states) and certificates, "
                    f"input policy '{roa['input_policy']}'",
                )


def _write_files(results: dict, out: Path) -> None:
    """results.json, Table 1 (JSON and Markdown) and the report (Markdown and HTML)."""
    from . import report

    (out / "results.json").write_text(json.dumps(json_safe(results), indent=2), encoding="utf-8")
    (out / "table1.json").write_text(json.dumps(json_safe(results["table1"]), indent=2), encoding="utf-8")
    (out / "table1.md").write_text(
        "# Table 1: auxiliary equilibria, the paper against trustuav\n\n"
        + "\n".join(report.table1_markdown(results))
        + "\n",
        encoding="utf-8",
    )
    md = report.markdown_report(results)
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "report.html").write_text(report.html_report(md, out), encoding="utf-8")


def _sweep_figures(ds, store: Path | None, dest: Path) -> list[str]:
    """Draw the trust map's figures and summary.json into ``dest``. They are a function of the
    cached result alone, so they are drawn once beside it and copied on later runs."""
    from ..sweep import report as sweep_report

    drawn = None if store is None else Path(f"{store}.report")
    if drawn is not None and not all((drawn / f).is_file() for f in ("summary.json", "explorer.html")):
        tmp = None
        try:  # a killed run's half-drawn folder is removed; a failed one's too
            remove_stale(drawn.parent, f".{drawn.name}.new-")
            tmp = staging_dir(f".{drawn.name}.new-", drawn.parent)
            sweep_report(ds, tmp, force=True)
            os.replace(tmp, drawn)
        except OSError:
            drawn = None
        finally:
            if tmp is not None and tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    if drawn is None:
        summ = sweep_report(ds, dest)
    else:
        shutil.copytree(drawn, dest)
        summ = json.loads((dest / "summary.json").read_text(encoding="utf-8"))
    return [f for f in summ.get("figures", []) if f.endswith(".png")]


# --------------------------------------------------------------------------- write
def _publish(staging: Path, out: Path) -> None:
    """Move the finished set from ``staging`` into ``out`` as a unit where possible
    (:func:`trustuav._io.publish_dir`): when ``out`` holds nothing but an earlier reproduction,
    the folders are swapped by two renames, so an interrupt leaves the old set or the new one;
    otherwise each file is replaced atomically, results.json last."""
    publish_dir(staging, out, {*OUTPUT_FILES, *EXTRA_DIRS}, last="results.json")


def reproduce(
    out_dir: str | Path,
    *,
    aircraft: Aircraft | None = None,
    overwrite: bool = False,
    on_step=None,
    roa: bool = True,
) -> dict:
    """Reproduce the paper's case study into ``out_dir``; returns ``results.json``'s content.

    The steps compute first (:func:`compute`), then everything is drawn and written into a
    staging folder beside ``out_dir`` (:func:`render`), and only then published; an
    interrupted run leaves the earlier reproduction as it was.

    Parameters
    ----------
    out_dir : str or Path
    aircraft : Aircraft, optional
        Defaults to the shipped reconstructed Langelaan MAV.
    overwrite : bool
        Replace the files of an earlier reproduction; without it, existing files are an error.
    on_step : callable, optional
        Progress: called as ``on_step(i, n, description)`` before each step.
    roa : bool
        Compute the regions of attraction of G1..G4 for the report's section 9 (``roa/``).
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TrustUAVError(f"{out} exists and is not a folder; choose another output folder")
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not overwrite:
        raise TrustUAVError(
            f"{out}/ already holds {', '.join(existing)}; pass overwrite=True to replace them, "
            "or choose another folder"
        )
    real = out.resolve()  # "." and "a/.." have a name here; a link, its target's folder
    parent = real.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        recover_dir(real)
        staging = staging_dir(f".{real.name}.new-", parent)
    except OSError as e:
        raise TrustUAVError(
            f"cannot write into {parent}: {e.strerror or e}; choose another output folder"
        ) from None
    try:
        results, art = compute(aircraft, on_step, roa=roa)
        if on_step is not None:
            on_step(len(STEPS), len(STEPS) + 1, "figures and report")
        results["wall_time_s"] = time.perf_counter() - t_start
        render(results, art, staging)
        _publish(staging, out)
    except OSError as e:
        raise TrustUAVError(f"cannot write the reproduction into {out}: {e.strerror or e}") from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return results
