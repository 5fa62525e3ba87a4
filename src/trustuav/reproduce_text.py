"""Figure captions and the 'what differs from the paper' notes of the reproduction report.

Each caption is a function of ``results.json``'s content, so that the numbers it quotes
are the ones computed in the same run.
"""

from __future__ import annotations


def _win(ws) -> str:
    if not ws:
        return "never"
    return ", ".join(f"[{a:g}, {b:g}] s" for a, b in ws)


def _fig07(r: dict) -> str:
    e = r["eq23"]
    s = e["sigma_max"]
    w = r["fig07"]["windows"]
    return (
        "σmax of the error matrix E(x) = A_G(x) − A0 along each controller's own flight from "
        "the paper's x0. All three start near zero (x0 is close to x_ref), rise as each closed "
        "loop leaves x_ref for its own auxiliary equilibrium, and settle within about 2 s. At "
        f"t_d = 3 s (dashed): G1 {s['G1']:.3f}, G3 {s['G3']:.3f}, G4 {s['G4']:.3f} (paper: "
        "0.9976, 0.1606, 0.6338), so G3 is the parent and G1, G4 its children. "
        f"Eq. 19 holds for G3 → G1 over {_win(w['G3<G1'])} and for G3 → G4 over "
        f"{_win(w['G3<G4'])}. As the paper observes, the order of G1 and G4 flips: G1 lies "
        f"below G4 in the first part of the transient ({_win(w['G1<G4'])}) and G4 below G1 at "
        f"steady state ({_win(w['G4<G1'])}). The y axis is logarithmic."
    )


def _fig08(r: dict) -> str:
    f8 = r["fig08"]
    rows = []
    for k, by_t in f8["verdicts"].items():
        ok = [t for t, v in by_t.items() if v["verified"]]
        rows.append(f"{k}: {'all' if len(ok) == len(by_t) else (', '.join(ok) + ' s' if ok else 'none')}")
    t1 = r["table1"]
    return (
        f"Altitude against downrange. The parent {f8['parent']} (blue) flies from x0; at each "
        f"decision point ({', '.join(f'{t:g}' for t in f8['decision_times'])} s, white circles) "
        "a child takes over and flies its own FCM: G1 (black) descends at "
        f"γ = {t1['G1']['gamma']:+.4f} rad, G4 (red) climbs at γ = {t1['G4']['gamma']:+.4f} rad, "
        f"the parent G3 descends at γ = {t1['G3']['gamma']:+.4f} rad. "
        + ("Every child converges (solid lines). " if f8["all_converged"] else "Dotted lines stopped early. ")
        + "The children are flown unsaturated, as in the paper; decision points "
        f"verified trustable with the input limits enforced: {'; '.join(rows)} (the thrust "
        "coefficient goes negative in each child's transient; see §4 and §6)."
    )


def _fig09(r: dict) -> str:
    f9 = r["fig09"]
    s = f9["sigma_max_at_t_d"]
    w = f9["windows_G3_parent"]
    return (
        "As Fig. 7 with G2 (black) in place of G1. At t_d = 3 s: G2 "
        f"{s['G2']:.3f}, G3 {s['G3']:.3f}, G4 {s['G4']:.3f}. With G3 as the parent, eq. 19 holds "
        f"for G3 → G4 over {_win(w['G4'])} and for G3 → G2 over {_win(w['G2'])}. In our "
        f"reconstruction G2 has the smallest σmax after the first transient, so by the paper's "
        f"own rule {f9['smallest_sigma_at_t_d']} would be the parent of this set; the paper's "
        "text implies G3 stays the parent (§6)."
    )


def _fig10(r: dict) -> str:
    parts = []
    for label, v in r["fig10"].items():
        s = v["sigma_max_at_t_d"]
        parts.append(
            f"{label} = {v['x0']}: all converge: {'yes' if all(v['converged'].values()) else 'no'}; "
            "σmax at 3 s " + ", ".join(f"{n} {x:.3f}" for n, x in s.items())
        )
    orders = {" < ".join(v["steady_state_order"]) for v in r["fig10"].values()}
    steady = (
        f"the steady-state order ({orders.pop()}) does not, because it is set by the auxiliary equilibria"
        if len(orders) == 1
        else f"even the steady-state order changes ({'; '.join(sorted(orders))})"
    )
    return (
        "As Fig. 9 from three other initial conditions (the paper gives none; these are ours, "
        "and each lies in the stability regions of G2, G3 and G4, checked by simulation). "
        "The transients, and with them the criterion in the first 2-3 s, change a great deal "
        f"with x0; {steady}. " + "; ".join(parts) + "."
    )


def _fig11(r: dict) -> str:
    f = r["fig11"]
    return (
        f"Thrust coefficient: parent {f['parent']} (blue) up to t_d = {f['t_d']:g} s, child "
        f"{f['child']} (black) after. This is the Fig. 9 combination whose thrust stays positive "
        f"through the transient, as the paper requires: min C_T = {f['CT_min']:.4f} (the orange "
        f"line is the limit C_T = 0). Verification: {f['reason']}. The criterion (eq. 19) says "
        f"{'yes' if f['ttt'] else 'no'} for this switch at 3 s, because G2's σmax is below G3's: "
        "a case where the heuristic and the verification disagree."
    )


def _fig12(r: dict) -> str:
    f = r["fig11"]  # Fig. 12 shows the same switch
    return (
        f"Elevator deflection for the same switch, {f['parent']} (blue) → {f['child']} (black) at "
        f"t_d = {f['t_d']:g} s, in degrees. The command jumps at the switch, because the two "
        "gains act on the same state differently, then settles at the child's trim elevator. "
        "It stays far inside the ±0.35 rad (±20°) default limit."
    )


CAPTIONS = {
    "fig07.png": {"title": "Fig. 7: transcription criterion for G1, G3, G4", "text": _fig07},
    "fig08.png": {"title": "Fig. 8: child FCMs branching from the parent", "text": _fig08},
    "fig09.png": {"title": "Fig. 9: controller options (G2, G3, G4)", "text": _fig09},
    "fig10.png": {
        "title": "Fig. 10: initial conditions influencing transcriptions",
        "text": _fig10,
    },
    "fig11.png": {"title": "Fig. 11: control transcription, thrust coefficient", "text": _fig11},
    "fig12.png": {"title": "Fig. 12: control transcription, elevator", "text": _fig12},
}


def _thrust(r: dict) -> str:
    vb = r["eq23"]["verified_by_policy"]
    return (
        "The paper calls both eq. 23 switches stable, and in its sense (Definition 5: the child "
        "converges, the Jacobian stays Hurwitz) we agree: "
        + ", ".join(f"{n} {'yes' if v['verified'] else 'no'}" for n, v in vb["ignore"].items())
        + ". But both children command a negative thrust coefficient in their transient, "
        "which the aircraft cannot produce (the paper itself requires C_T ≥ 0): "
        + "; ".join(f"{n}: {v['reason']}" for n, v in vb["check"].items())
        + ". Flown with the thrust clipped at zero: "
        + "; ".join(f"{n}: {v['reason']}" for n, v in vb["saturate"].items())
        + ". The paper says of these examples that 'it is difficult to impose control input "
        "constraints'. trustuav's default verdict enforces the limits, so `verified` in "
        "results.json is false for both; `verified_by_policy` holds all three readings. The "
        "transient is a property of the printed gains on the printed (A, B), which our model "
        "matches, not of the reconstructed data."
    )


def _data(r: dict) -> str:
    lin = r["comparison"]["linearization"]
    rel = r["comparison"]["eq23"]["rel_diff"]
    worst = max(rel, key=rel.get)
    return (
        "The paper's source data (Langelaan's MAV) are not at hand. trustuav's data were "
        "reconstructed so that the model's linearisation at the paper's reference point "
        "matches the printed A and B to their 4 decimals (largest deviation "
        f"{max(lin['max_abs_diff_A'], lin['max_abs_diff_B']):.1e}, in {lin['worst_entry']}). "
        "Mass, chord and I_yy were chosen; only the products that enter A and B are pinned "
        "down. The residual differences in Table 1 and eq. 23 (the largest: σmax of "
        f"{worst} is {100 * rel[worst]:.1f} % off the paper's) come from this and from the "
        "paper's 4-decimal rounding of the gains and of A and B."
    )


def _g4(r: dict) -> str:
    placed = ", ".join(f"{p[0]:.2f}{p[1]:+.2f}j" for p in r["controllers"]["G4"]["poles"] if p[1] >= 0)
    return (
        "G4 as printed does not place the poles printed with it (−3 ± 7.5j, −2 ± 2.0j): it "
        f"places {placed} and their conjugates. trustuav uses G4 as printed and reports the "
        f"poles it places; §2 shows the {r['comparison']['poles']['G4']['max_abs_diff']:.2f} "
        "mismatch, which is in the paper's numbers, not in ours."
    )


def _krasovskii(r: dict) -> str:
    c = r["eq23"]["candidates"]
    rising = {n: v["verification"]["krasovskii_first_increase"] for n, v in c.items()}
    bad = {n: t for n, t in rising.items() if t is not None}
    if not bad:
        return (
            "With P from A0ᵀP + PA0 = −I, V̇_K stays negative along both eq. 23 switches, as "
            "SPEC §4 expects. trustuav reports it beside the verdict."
        )
    parent = r["eq23"]["parent"]
    return (
        "With P from A0ᵀP + PA0 = −I, V̇_K turns positive after the "
        + ", ".join(f"{parent} → {n} switch (first at t = {t:.3g} s)" for n, t in bad.items())
        + ", although "
        + ("that switch converges" if len(bad) == 1 else "those switches converge")
        + " with a Hurwitz Jacobian throughout. V̇_K < 0 is sufficient for stability, not "
        "necessary (P is built for A0, and σmax(E) exceeds the Bauer-Fike radius R/κ there), "
        "so trustuav reports it (`krasovskii_decreasing`) beside the verdict rather than in it."
    )


def _fig9_parent(r: dict) -> str:
    s = r["fig09"]["sigma_max_at_t_d"]
    return (
        "The paper says the Fig. 7 conclusions carry over when G2 replaces G1. In our "
        f"reconstruction G2's σmax at t_d = 3 s ({s['G2']:.3f}) is below G3's ({s['G3']:.3f}), "
        f"so eq. 19 would make {r['fig09']['smallest_sigma_at_t_d']} the parent; with G3 kept "
        "as the parent, G2 fails the criterion, yet the G3 → G2 switch verifies (Fig. 11). The "
        "paper prints no σmax values for Fig. 9, so we cannot tell whether its G2 differs."
    )


DIFFERENCES = [
    ("Aircraft data", _data),
    ("G4's poles", _g4),
    (
        "Ascent and descent labels",
        "The paper's Table 1 labels G1 and G3 'Ascent' and G2 and G4 'Descent'. It uses the "
        "sign of dZ_i/dX_i = −tan(θ−α) with Z_i pointing down, so a positive slope is a loss of "
        "altitude. Physically G1 and G3 descend (γ < 0) and G2 and G4 climb (γ > 0), as Fig. 8 "
        "shows. trustuav reports both: `fcm` is the physical mode, `paper_label` the paper's word.",
    ),
    ("Input limits and the eq. 23 verdict", _thrust),
    ("The Krasovskii function", _krasovskii),
    ("Parent of the Fig. 9 set", _fig9_parent),
]
