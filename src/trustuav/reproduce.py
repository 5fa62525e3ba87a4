"""``trustuav reproduce``: the paper's case study, side by side with the paper's numbers.

Writes into one directory:

- ``table1.json``, ``table1.md``: Table 1 alone (the format of ``trustuav aux --json``);
- ``results.json``: linearisation, controllers, Table 1, eq. 23, the paper's printed values
  under ``"paper"``, the comparison, and the list of figures (schema:
  ``data/results.schema.json``);
- ``fig07.png`` ... ``fig12.png``: the paper's Figures 7-12 (SPEC.md §6);
- ``report.md`` and ``report.html`` (self-contained, figures embedded).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from ._numerics import json_safe
from .aircraft import Aircraft
from .design import paper_controllers
from .equilibria import auxiliary_equilibrium, classify_fcm
from .errors import TrustUAVError
from .linearize import linearize
from .monitor import monitor_trajectory
from .paper import paper_reference, paper_values, paper_x0
from .simulate import simulate
from .trust import INPUT_POLICIES, criterion_windows, transcription, verify_switch

__all__ = ["FIG10_INITIAL_CONDITIONS", "OUTPUT_FILES", "TOLERANCES", "reproduce"]

TOLERANCES = {
    "A_B": 1.5e-4,
    "poles": 0.01,
    "V": 0.002,
    "alpha": 0.0003,
    "theta": 0.0015,
    "gamma": 0.0015,
    "sigma_rel": 0.10,
}
"""Reproduction tolerances (SPEC.md §6; A and B as in the tests)."""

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
FIG11_CHILD = "G2"

FIGURES = ("fig07.png", "fig08.png", "fig09.png", "fig10.png", "fig11.png", "fig12.png")
OUTPUT_FILES = ("results.json", "table1.json", "table1.md", *FIGURES, "report.md", "report.html")


def _poles(ps) -> list[list[float]]:
    return [[float(complex(p).real), float(complex(p).imag)] for p in ps]


def _match_poles(paper: np.ndarray, ours: np.ndarray) -> float:
    """Largest distance from each printed pole to the nearest placed pole."""
    return float(max(np.min(np.abs(ours - p)) for p in paper))


def _entry(name: str, d: np.ndarray) -> str:
    i, j = np.unravel_index(np.argmax(d), d.shape)
    return f"{name}[{i},{j}]"


def _compare(results: dict, paper: dict) -> dict:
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
        ours = np.array([complex(*p) for p in c["poles"]])
        printed = np.array([complex(*p) for p in paper["controllers"][n]["poles"]])
        d = _match_poles(printed, ours)
        cmp["poles"][n] = {
            "max_abs_diff": d,
            "tolerance": tol["poles"],
            "within": bool(d <= tol["poles"]),
        }
    for n, row in results["table1"].items():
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
    rel = {n: abs(e["sigma_max"][n] - pe["sigma_max"][n]) / pe["sigma_max"][n] for n in pe["sigma_max"]}
    cmp["eq23"] = {
        "rel_diff": rel,
        "tolerance_rel": tol["sigma_rel"],
        "within": {n: bool(v <= tol["sigma_rel"]) for n, v in rel.items()},
        "same_parent": e["parent"] == pe["parent"],
        "same_children": sorted(e["children"]) == sorted(pe["children"]),
        "same_verified": {n: e["verified"][n] == pe["verified"][n] for n in pe["verified"]},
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
            # The paper reports both switches as stable (its Definition 5; Fig. 8).
            "verified": {k: True for k in pv["eq23"]["children"]},
        },
    }


def reproduce(
    out_dir: str | Path,
    *,
    aircraft: Aircraft | None = None,
    overwrite: bool = False,
    console: Console | None = None,
    progress: bool = True,
) -> dict:
    """Reproduce the paper's case study into ``out_dir``; returns ``results.json``'s content.

    Parameters
    ----------
    out_dir : str or Path
    aircraft : Aircraft, optional
        Defaults to the shipped reconstructed Langelaan MAV.
    overwrite : bool
        Replace the files of an earlier reproduction; without it, existing files are an error.
    console : rich Console, optional
        Where the progress display goes (stderr by default).
    progress : bool
        Show the progress display.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not overwrite:
        raise TrustUAVError(
            f"{out}/ already holds {', '.join(existing)}; pass --force (overwrite=True) to replace "
            "them, or choose another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    ac = aircraft or Aircraft.default()
    pv = paper_values()
    x0 = paper_x0()
    console = console or Console(stderr=True)

    from . import figures, report

    steps = [
        "linearise and load G1..G4",
        "auxiliary equilibria (Table 1)",
        "eq. 23 transcription at t_d = 3 s",
        "Fig. 7",
        "Fig. 8 flight paths",
        "Fig. 9",
        "Fig. 10",
        "Figs. 11-12",
        "report",
    ]
    prog = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=console,
        disable=not progress,
        transient=False,
    )
    with prog:
        task = prog.add_task(steps[0], total=len(steps))

        def step(i: int) -> None:
            prog.update(task, completed=i, description=steps[min(i, len(steps) - 1)])

        # -- linearisation and controllers
        model = linearize(ac, *paper_reference())
        cs = paper_controllers(ac)
        results: dict = {
            "linearization": {
                "A": model.A.tolist(),
                "B": model.B.tolist(),
                "state": model.x_ref.tolist(),
                "input": model.u_ref.tolist(),
                "f_ref": model.f_ref.tolist(),
            },
            "controllers": {n: c.summary() for n, c in cs.items()},
            "aircraft": {"name": ac.name, "source": ac.source},
        }
        step(1)

        # -- Table 1
        fcms = {n: auxiliary_equilibrium(c) for n, c in cs.items()}
        results["table1"] = {n: f.to_dict() for n, f in fcms.items()}
        step(2)

        # -- eq. 23
        eq_set = {n: cs[n] for n in pv["eq23"]["sigma_max"]}
        tr = transcription(eq_set, x0, T_D, t_final=T_SIGMA, input_policy="check")
        # The other readings of the input limits need only the switch flown again, not the
        # criterion: the candidates' flights from x0 do not depend on the policy.
        by_policy = {"check": {n: c.verification for n, c in tr.candidates.items()}}
        for pol in INPUT_POLICIES:
            if pol != "check":
                by_policy[pol] = {
                    n: verify_switch(cs[tr.parent], cs[n], x0, T_D, input_policy=pol, child_fcm=tr.fcms[n])
                    for n in tr.candidates
                }
        results["eq23"] = {
            "t_d": T_D,
            "sigma_max": tr.sigma_max,
            "parent": tr.parent,
            "children": tr.children,
            "verified": {n: c.verification.verified for n, c in tr.candidates.items()},
            "input_policy": "check",
            "reasons": {n: c.verification.reason for n, c in tr.candidates.items()},
            "sstt": {n: c.sstt for n, c in tr.candidates.items()},
            "sigma_parent_aux": tr.sigma_parent_aux,
            "windows": {n: c.windows for n, c in tr.candidates.items()},
            "verified_by_policy": {
                pol: {n: {"verified": v.verified, "reason": v.reason} for n, v in vs.items()}
                for pol, vs in by_policy.items()
            },
            "candidates": {n: c.to_dict() for n, c in tr.candidates.items()},
        }
        step(3)

        def save(fig, name: str) -> None:
            fig.savefig(out / name, dpi=130)
            figures.plt.close(fig)

        # -- Fig. 7
        m7 = tr.monitors
        results["fig07"] = {
            "windows": {
                f"{a}<{b}": criterion_windows(m7[a].time, m7[a].sigma_max, m7[b].sigma_max)
                for a in m7
                for b in m7
                if a != b
            }
        }
        save(
            figures.sigma_plot(
                tr.monitors,
                t_d=T_D,
                title="Fig. 7: transcription criterion, σmax(E) from x0 (G1 black, G3 blue, G4 red)",
            ),
            "fig07.png",
        )
        step(4)

        # -- Fig. 8
        parent = tr.parent
        ptraj = simulate(ac, cs[parent], x0, FIG8_T_FINAL, dt=0.05)
        kids: dict = {}
        fig8_verdicts: dict = {}
        for k in tr.candidates:
            kids[k] = []
            for td in FIG8_DECISIONS:
                v = verify_switch(
                    cs[parent],
                    cs[k],
                    x0,
                    td,
                    horizon=FIG8_T_FINAL - td,
                    input_policy="check",
                    dt=0.05,
                    child_fcm=fcms[k],
                )
                kids[k].append(v.trajectory)
                fig8_verdicts.setdefault(k, {})[f"{td:g}"] = {
                    "verified": v.verified,
                    "reason": v.reason,
                }
        results["fig08"] = {
            "parent": parent,
            "decision_times": list(FIG8_DECISIONS),
            "verdicts": fig8_verdicts,
            "all_converged": all(t.completed for ts in kids.values() for t in ts),
        }
        save(
            figures.flight_paths(
                ptraj,
                kids,
                title=f"Fig. 8: child FCMs branching from parent {parent} at decision points (from x0)",
            ),
            "fig08.png",
        )
        step(5)

        # -- Fig. 9
        set9 = {n: cs[n] for n in ("G2", "G3", "G4")}
        tr9 = transcription(set9, x0, T_D, t_final=T_SIGMA, parent="G3")
        auto9 = min(tr9.sigma_max, key=tr9.sigma_max.get)
        results["fig09"] = {
            "sigma_max_at_t_d": tr9.sigma_max,
            "smallest_sigma_at_t_d": auto9,
            "windows_G3_parent": {n: c.windows for n, c in tr9.candidates.items()},
        }
        save(
            figures.sigma_plot(
                tr9.monitors,
                t_d=T_D,
                title="Fig. 9: controller options, σmax(E) from x0 (G2 black, G3 blue, G4 red)",
            ),
            "fig09.png",
        )
        step(6)

        # -- Fig. 10
        panels, fig10 = {}, {}
        for label, xi in FIG10_INITIAL_CONDITIONS.items():
            mons, ok = {}, {}
            for n, c in set9.items():
                traj = simulate(
                    ac,
                    c,
                    xi,
                    T_SIGMA,
                    timepts=np.union1d(np.arange(0, T_SIGMA + 0.005, 0.01), [T_D]),
                )
                ok[n] = traj.completed
                mons[n] = monitor_trajectory(traj)
            sig = {n: float(m.sigma_max[m.at(T_D)]) for n, m in mons.items()}
            final = {n: float(m.sigma_max[-1]) for n, m in mons.items()}
            panels[f"{label} = {xi}"] = mons
            fig10[label] = {
                "x0": xi,
                "converged": ok,
                "sigma_max_at_t_d": sig,
                "smallest_sigma": min(sig, key=sig.get),
                "steady_state_order": sorted(final, key=final.get),
            }
        results["fig10"] = fig10
        save(
            figures.sigma_panels(
                panels,
                t_d=T_D,
                title="Fig. 10: initial conditions influencing transcriptions (G2 black, G3 blue, G4 red)",
            ),
            "fig10.png",
        )
        step(7)

        # -- Figs. 11-12
        v11 = verify_switch(
            cs["G3"], cs[FIG11_CHILD], x0, T_D, horizon=T_SIGMA - T_D, child_fcm=fcms[FIG11_CHILD]
        )
        results["fig11"] = {
            "parent": "G3",
            "child": FIG11_CHILD,
            "t_d": T_D,
            "verified": v11.verified,
            "reason": v11.reason,
            "ttt": bool(tr9.sigma_max["G3"] < tr9.sigma_max[FIG11_CHILD]),
            "CT_min": float(v11.trajectory.inputs[:, 0].min()),
        }
        save(
            figures.control_transcription(
                v11.trajectory,
                input_index=0,
                t_d=T_D,
                limits=(ac.input_lower[0], ac.input_upper[0]),
                title="Fig. 11: control transcription, thrust coefficient "
                f"(G3 → {FIG11_CHILD} at t_d = {T_D:g} s)",
                ylabel="thrust coefficient C_T (–)",
            ),
            "fig11.png",
        )
        save(
            figures.control_transcription(
                v11.trajectory,
                input_index=1,
                t_d=T_D,
                title=f"Fig. 12: control transcription, elevator (G3 → {FIG11_CHILD} at t_d = {T_D:g} s)",
                ylabel="elevator δe (deg)",
                scale=180.0 / np.pi,
            ),
            "fig12.png",
        )
        step(8)

        # -- comparison, files, report
        results["paper"] = _paper_section(pv)
        results["comparison"] = _compare(results, results["paper"])
        results["tolerances"] = TOLERANCES
        results["figures"] = list(FIGURES)
        results["files"] = list(OUTPUT_FILES)
        results["wall_time_s"] = time.perf_counter() - t_start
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
        step(9)
    console.print(f"reproduced in {results['wall_time_s']:.1f} s → {out}/")
    return results
