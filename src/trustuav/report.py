"""The reproduction report: Markdown, and a self-contained HTML page with the figures embedded."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import markdown

from . import __version__
from .equilibria import LABEL_NOTE
from .reproduce_text import CAPTIONS, DIFFERENCES

__all__ = ["html_report", "markdown_report", "table1_markdown"]


def _ok(flag: bool) -> str:
    return "✓ yes" if flag else "✗ no"


def _pole(p) -> str:
    re_, im = p
    return f"{re_:.3f}{im:+.3f}j" if im else f"{re_:.3f}"


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def table1_markdown(r: dict) -> list[str]:
    """Table 1, paper against ours, as Markdown lines (also written alone as table1.md)."""
    p, cmp, tol = r["paper"], r["comparison"], r["tolerances"]
    rows = []
    names = {"V": ("V_a (m/s)", 0), "alpha": ("α_a (rad)", 1), "theta": ("θ_a (rad)", 2)}
    for n, row in r["table1"].items():
        pr, c = p["table1"][n], cmp["table1"][n]
        for k, (label, idx) in names.items():
            rows.append(
                [
                    n,
                    label,
                    f"{pr['state'][idx]:.4f}",
                    f"{row['state'][idx]:.5f}",
                    f"{c['abs_diff'][k]:.1e}",
                    f"{tol[k]:g}",
                    _ok(c["within"][k]),
                ]
            )
        rows.append(
            [
                n,
                "γ = θ−α (rad)",
                f"{pr['gamma']:.4f}",
                f"{row['gamma']:.5f}",
                f"{c['abs_diff']['gamma']:.1e}",
                f"{tol['gamma']:g}",
                _ok(c["within"]["gamma"]),
            ]
        )
    out = [_table(["G", "quantity", "paper", "ours", "\\|Δ\\|", "tolerance", "within"], rows), ""]
    rows = [
        [
            n,
            f"{row['gamma']:+.4f}",
            f"{row['climb_rate']:+.3f}",
            row["fcm"],
            row["paper_label"],
            p["table1"][n]["paper_label"],
        ]
        for n, row in r["table1"].items()
    ]
    out += [
        _table(
            [
                "G",
                "γ (rad)",
                "climb rate ḣ (m/s)",
                "physical FCM",
                "paper's label (ours)",
                "paper's label (printed)",
            ],
            rows,
        ),
        "",
        LABEL_NOTE,
    ]
    return out


def markdown_report(r: dict) -> str:
    """The report as Markdown, from ``results.json``'s content."""
    p, cmp, tol = r["paper"], r["comparison"], r["tolerances"]
    e, pe = r["eq23"], p["eq23"]
    lin = cmp["linearization"]
    t1_ok = all(all(v["within"].values()) for v in cmp["table1"].values())
    eq_ok = all(cmp["eq23"]["within"].values())
    out = [
        "# trustuav: the paper's case study, reproduced",
        "",
        "Ashokkumar, York & Gruber, *Trustable UAV for Higher Level Control Architectures*, "
        "Aerospace Science and Technology (2017). Every number below was computed by "
        f"trustuav {__version__} from the aircraft data file `{r['aircraft']['source']}`, "
        f"in {r['wall_time_s']:.1f} s.",
        "",
        "## Summary",
        "",
        _table(
            ["check", "result", "tolerance", "within"],
            [
                [
                    "A and B at the paper's reference point",
                    f"max \\|Δ\\| = {max(lin['max_abs_diff_A'], lin['max_abs_diff_B']):.2e} "
                    f"({lin['worst_entry']})",
                    f"{tol['A_B']:g}",
                    _ok(lin["within"]),
                ],
                [
                    "poles of G1..G3",
                    ", ".join(f"{n}: {cmp['poles'][n]['max_abs_diff']:.4f}" for n in ("G1", "G2", "G3")),
                    f"{tol['poles']:g}",
                    _ok(all(cmp["poles"][n]["within"] for n in ("G1", "G2", "G3"))),
                ],
                [
                    "poles of G4 (as printed)",
                    f"{cmp['poles']['G4']['max_abs_diff']:.3f}",
                    f"{tol['poles']:g}",
                    _ok(cmp["poles"]["G4"]["within"]) + " (explained below)",
                ],
                [
                    "Table 1, auxiliary equilibria",
                    "all entries" if t1_ok else "see §3",
                    "SPEC §6",
                    _ok(t1_ok),
                ],
                [
                    "eq. 23, σmax at t_d = 3 s",
                    ", ".join(f"{n}: {100 * v:.1f} %" for n, v in cmp["eq23"]["rel_diff"].items()),
                    f"{100 * tol['sigma_rel']:g} %",
                    _ok(eq_ok),
                ],
                [
                    "eq. 23, parent and children",
                    f"parent {e['parent']}, children {', '.join(e['children'])}",
                    "same as paper",
                    _ok(cmp["eq23"]["same_parent"] and cmp["eq23"]["same_children"]),
                ],
                [
                    "switches verified trustable (inputs within limits)",
                    ", ".join(f"{n}: {'yes' if v else 'no'}" for n, v in e["verified"].items()),
                    "paper: both",
                    _ok(all(cmp["eq23"]["same_verified"].values())) + " (explained below)",
                ],
            ],
        ),
        "",
        "## 1. Linear model at the paper's reference point",
        "",
        f"x_ref = {r['linearization']['state']}, u_ref = {r['linearization']['input']}. "
        f"The model's own Jacobians (automatic differentiation) against the paper's printed A "
        f"and B (4 decimals). At this point f(x_ref, u_ref) = "
        f"[{', '.join(f'{v:.5f}' for v in r['linearization']['f_ref'])}]: it is not an exact "
        "equilibrium, which is why each gain flies its own FCM.",
        "",
    ]
    rows = []
    for mat in ("A", "B"):
        ours, pap = r["linearization"][mat], p["linearization"][mat]
        for i, row in enumerate(ours):
            for j, v in enumerate(row):
                d = abs(v - pap[i][j])
                if pap[i][j] != 0 or abs(v) > 1e-12:
                    rows.append(
                        [
                            f"{mat}[{i},{j}]",
                            f"{pap[i][j]:.4f}",
                            f"{v:.6f}",
                            f"{d:.1e}",
                            _ok(d <= tol["A_B"]),
                        ]
                    )
    out += [
        _table(["entry", "paper", "ours", "\\|Δ\\|", "within"], rows),
        "",
        "(Entries that are zero in both are left out.)",
        "",
    ]

    out += ["## 2. Controllers: the poles they place", ""]
    rows = []
    for n, c in r["controllers"].items():
        rows.append(
            [
                n,
                ", ".join(_pole(z) for z in p["controllers"][n]["poles"]),
                ", ".join(_pole(z) for z in c["poles"]),
                f"{cmp['poles'][n]['max_abs_diff']:.4f}",
                f"{c['kappa']:.2f}",
                f"{c['bauer_fike_radius']:.4f}",
                _ok(cmp["poles"][n]["within"]),
            ]
        )
    out += [
        _table(
            [
                "G",
                "paper's poles",
                "placed by the printed gain",
                "max \\|Δ\\|",
                "κ(V)",
                "R/κ",
                "within",
            ],
            rows,
        ),
        "",
        "κ(V) is the condition number of A0's unit-column eigenvector matrix; R/κ is the "
        "Bauer-Fike radius: σmax(E) below it guarantees a Hurwitz closed-loop Jacobian.",
        "",
        "## 3. Auxiliary equilibria and flight control modes (Table 1)",
        "",
    ]
    out += table1_markdown(r)
    out += [
        "",
        "## 4. Transcription at t_d = 3 s (eq. 23) and verification",
        "",
        "Each controller is flown alone from the paper's x0 = [21.0210, 0.0002, 0.0001, 0.0001]; "
        "σmax(E) at t_d picks the parent (smallest) and the children (eq. 19).",
        "",
    ]
    rows = [
        [
            n,
            f"{pe['sigma_max'][n]:.4f}",
            f"{e['sigma_max'][n]:.4f}",
            f"{100 * cmp['eq23']['rel_diff'][n]:.1f} %",
            _ok(cmp["eq23"]["within"][n]),
        ]
        for n in pe["sigma_max"]
    ]
    out += [
        _table(["G", "paper σmax", "ours σmax", "rel. Δ", "within 10 %"], rows),
        "",
        f"Parent: paper **{pe['parent']}**, ours **{e['parent']}**. Children by eq. 19: paper "
        f"{', '.join(pe['children'])}; ours {', '.join(e['children'])}. σmax of the parent at its "
        f"own auxiliary equilibrium (eq. 20) = {e['sigma_parent_aux']:.4f}.",
        "",
        "Verification flies the child from the switch point x_p(t_d) for 30 s. Three ways of "
        "treating the input limits (C_T ≥ 0, |δe| ≤ 0.35 rad):",
        "",
    ]
    rows = []
    for n in e["verified"]:
        vb = e["verified_by_policy"]
        cand = e["candidates"][n]
        rows.append(
            [
                f"{e['parent']} → {n}",
                _ok(cand["ttt"]),
                _ok(cand["sstt"]),
                _ok(vb["ignore"][n]["verified"]),
                _ok(vb["check"][n]["verified"]),
                _ok(vb["saturate"][n]["verified"]),
                f"{cand['max_real_eig']:.3f}",
                "yes" if pe["verified"].get(n) else "no",
            ]
        )
    out += [
        _table(
            [
                "switch",
                "TTT (eq. 19)",
                "SSTT (eq. 20)",
                "stable, paper's Def. 5 (`ignore`)",
                "inputs within limits (`check`, default)",
                "flown clipped (`saturate`)",
                "worst Re λ(A_G)",
                "paper",
            ],
            rows,
        ),
        "",
    ]
    for pol in ("check", "saturate"):
        for n, v in e["verified_by_policy"][pol].items():
            out.append(f"- `{pol}`, {e['parent']} → {n}: {v['reason']}")
    out += ["", "## 5. Figures", ""]
    for f in r["figures"]:
        out += [
            f"### {CAPTIONS[f]['title']}",
            "",
            f"![{CAPTIONS[f]['title']}]({f})",
            "",
            CAPTIONS[f]["text"](r),
            "",
        ]
    out += ["## 6. What differs from the paper, and why", ""]
    for title, text in DIFFERENCES:
        out += [f"**{title}.** " + (text(r) if callable(text) else text), ""]
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif; color: #1d2430;
       max-width: 1050px; margin: 2em auto; padding: 0 1.2em; line-height: 1.5; }
h1 { border-bottom: 3px solid #2a6fb0; padding-bottom: .3em; }
h2 { margin-top: 2em; border-bottom: 1px solid #d0d7de; padding-bottom: .2em; }
h3 { margin-top: 1.6em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #d0d7de; padding: 4px 9px; text-align: left; vertical-align: top; }
th { background: #eef3f8; }
tr:nth-child(even) td { background: #f8fafc; }
td.ok { color: #116329; font-weight: 600; }
td.bad { color: #b42318; font-weight: 600; background: #fff1f0 !important; }
img { max-width: 100%; border: 1px solid #d0d7de; border-radius: 4px; }
code { background: #f3f4f6; padding: 0 .25em; border-radius: 3px; }
"""


def html_report(md: str, figure_dir: str | Path) -> str:
    """A self-contained HTML page of the Markdown report, with the PNGs embedded."""
    body = markdown.markdown(md, extensions=["tables"])
    fdir = Path(figure_dir)

    def embed(m: re.Match) -> str:
        data = base64.b64encode((fdir / m.group(1)).read_bytes()).decode("ascii")
        return f'src="data:image/png;base64,{data}"'

    body = re.sub(r'src="(fig\d\d\.png)"', embed, body)
    body = body.replace("<td>✓ yes", '<td class="ok">✓ yes').replace("<td>✗ no", '<td class="bad">✗ no')
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        "<title>trustuav: reproduction report</title>"
        f"<style>{_CSS}</style></head><body>\n{body}\n</body></html>\n"
    )
