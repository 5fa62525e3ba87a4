"""The docs are tested: every fenced block of README.md and docs/*.md is marked, and what a
marked block says runs and prints what the docs show.

The mark is an HTML comment on the line before the block (GitHub renders nothing for it):

``<!-- test: run -->``
    Run the block. ``sh``/``console``/``bash`` blocks: every ``trustuav ...`` command (a
    ``$ `` prompt line, or, in a block without prompts, every line; ``#`` comments and ``\\``
    continuations as in a shell) runs through the CLI (``trustuav.cli.app``, the code the
    ``.venv/bin/trustuav`` entry point calls; :func:`test_the_entry_point_is_the_app_the_blocks_run`
    runs that executable itself), in a fresh temporary folder that links the checkout's
    ``missions``, ``sweeps``, ``benchmarks``, ``src`` and ``examples``, so that inputs are found
    and every output lands in the temporary folder. The lines after a ``$`` command, up to the
    next command or blank line, are its printed output: exit status 2 is expected when they
    start with ``error:``, else 0, and their numbers are compared with what it prints.
    ``python`` blocks are exec'd in the same kind of folder. ``toml`` blocks are loaded as the
    file they show, named by ``as="aircraft|controllers|sweep|mission|instructions|uncertainty"``.
``<!-- test: run slow -->``
    The same, under ``@pytest.mark.slow`` (more than about 5 s).
``<!-- test: output -->``
    The printed output of the ``run`` block before it: its numbers are compared with what that
    block printed. ``<!-- test: output of="NAME" -->`` compares them instead with
    ``OUTPUTS[NAME]()``, the library's own numbers (the model page's equations and values).
``<!-- test: skip reason="..." -->``
    Not run, with the reason (a make target, a cluster, a run of minutes, a picture).

Numbers are compared to the precision the docs print them with: every number of the docs'
output must be found, in order, among the numbers printed (``...`` in the docs may leave any
out), within half a unit of its last printed digit. A docs number below 1e-10 written in
e-notation (a residual, a final distance) is numerical noise: any printed number below 1e-10
in magnitude matches it.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINKED = ("missions", "sweeps", "benchmarks", "src", "examples")
"""Folders of the checkout that a block's temporary folder links, for the inputs the docs name."""
SHELLS = ("sh", "console", "bash", "shell")

FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>```+|~~~+)(?P<lang>[\w+-]*)[ \t]*(?P<rest>\S.*)?$")
MARK = re.compile(r"^\s*<!--\s*test:\s*(?P<kind>[\w-]+)(?P<attrs>.*?)-->\s*$")
ATTR = re.compile(r'(\w+)(?:="([^"]*)")?')
KINDS = {"run", "skip", "output"}
FLAGS = {"run": {"slow", "as"}, "skip": {"reason"}, "output": {"of"}}


@dataclass
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    text: str
    kind: str | None = None  # run, skip, output; None: unmarked
    attrs: dict = field(default_factory=dict)
    mark_error: str | None = None

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"

    @property
    def slow(self) -> bool:
        return "slow" in self.attrs


def parse_blocks(text: str, path: Path = ROOT / "doc.md") -> list[Block]:
    """The fenced blocks of a Markdown text, each with the mark on the line before it."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, indent = m.group("fence"), m.group("indent")
        j = i + 1
        while j < len(lines) and not re.match(
            rf"^[ \t]*{re.escape(fence[0])}{{{len(fence)},}}[ \t]*$", lines[j]
        ):
            j += 1
        body = [ln[len(indent) :] if ln.startswith(indent) else ln.lstrip() for ln in lines[i + 1 : j]]
        b = Block(path, i + 1, m.group("lang").lower(), "\n".join(body))
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mk = MARK.match(lines[k]) if k >= 0 else None
        if mk:
            b.kind = mk.group("kind")
            b.attrs = {a: v for a, v in ATTR.findall(mk.group("attrs"))}
            if b.kind not in KINDS:
                b.mark_error = f"unknown mark 'test: {b.kind}' (one of {', '.join(sorted(KINDS))})"
            elif set(b.attrs) - FLAGS[b.kind]:
                b.mark_error = f"'test: {b.kind}' takes {sorted(FLAGS[b.kind])}, got {sorted(b.attrs)}"
            elif b.kind == "skip" and not b.attrs.get("reason", "").strip():
                b.mark_error = 'a skip says why: <!-- test: skip reason="..." -->'
        blocks.append(b)
        i = j + 1
    return blocks


BLOCKS = [b for p in DOCS for b in parse_blocks(p.read_text(encoding="utf-8"), p)]


# --------------------------------------------------------------------------- numbers
NUMBER = re.compile(
    r"(?<![\w.])(?P<sign>[−+] (?=\d)|[-−+]?)(?P<mant>\d+(?:\.\d*)?|\.\d+)"
    r"(?:[eE](?P<exp>[-−+]?\d+))?j?(?!\w)(?!\.\d)"
)


@dataclass(frozen=True)
class Num:
    value: float
    tol: float  # half a unit of the last printed digit
    token: str


def numbers(text: str) -> list[Num]:
    """The numbers of a text with the precision each is written to. A number glued to a word
    (``G3``, ``x0``, ``fig07``) is a name, not a number; ``−`` is a minus, and so is ``− `` in a
    formula (``0.1723·C_L⁴ − 0.3161·C_L³``); ``5.5j`` is 5.5."""
    out = []
    for m in NUMBER.finditer(text):
        mant, exp = m.group("mant"), (m.group("exp") or "0").replace("−", "-")
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        sign = -1.0 if m.group("sign").strip() in ("-", "−") else 1.0
        value = sign * float(mant) * 10.0 ** int(exp)
        out.append(Num(value, 0.5 * 10.0 ** (int(exp) - decimals), m.group(0)))
    return out


NOISE = 1e-10


def _matches(want: Num, got: float) -> bool:
    if abs(want.value) < NOISE and "e" in want.token.lower():
        return abs(got) < NOISE
    return abs(got - want.value) <= want.tol * (1 + 1e-9) + 1e-12 * abs(want.value)


def compare_numbers(expected: str, printed: str) -> list[str]:
    """Every number of ``expected`` found, in order, among those of ``printed``: the
    problems, empty when all are (each the first docs number that is not found, with what
    the print holds near where the search stood)."""
    got = [n.value for n in numbers(printed)]
    k = 0
    for want in numbers(expected):
        j = next((j for j in range(k, len(got)) if _matches(want, got[j])), None)
        if j is None:
            near = ", ".join(f"{v:.6g}" for v in got[k : k + 8]) or "nothing"
            return [f"the docs print {want.token}; after the numbers matched so far the output has {near}"]
        k = j + 1
    return []


# --------------------------------------------------------------------------- commands
@dataclass
class Command:
    argv: list[str]
    expected: str  # the docs' printed output ('' when the docs show none)
    line: str


def shell_commands(block: Block) -> list[Command]:
    """The commands of a shell block (``$`` prompts with their output, or one per line)."""
    lines = block.text.splitlines()
    prompt = any(ln.startswith("$ ") for ln in lines)
    cmds: list[Command] = []
    i = 0
    while i < len(lines):
        ln = lines[i]
        if not ln.strip() or (prompt and not ln.startswith("$ ")):
            i += 1
            continue
        src = ln[2:] if prompt else ln
        while src.rstrip().endswith("\\") and i + 1 < len(lines):
            i += 1
            src = src.rstrip()[:-1] + " " + lines[i]
        i += 1
        out = []
        if prompt:
            while i < len(lines) and lines[i].strip() and not lines[i].startswith("$ "):
                out.append(lines[i])
                i += 1
        argv = shlex.split(src, comments=True)
        cmds.append(Command(argv, "\n".join(out), src.strip()))
    return cmds


@pytest.fixture
def docs_dir(tmp_path, monkeypatch):
    """A fresh working folder that links the checkout's input folders; the cwd of a block."""
    for name in LINKED:
        if (ROOT / name).exists():
            (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run_cli(argv: list[str]) -> tuple[int, str]:
    """One ``trustuav`` command through the app; (exit status, stdout and stderr)."""
    from typer.testing import CliRunner

    from trustuav.cli import app

    try:
        runner = CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart on its own
        runner = CliRunner()
    res = runner.invoke(app, argv, env={"COLUMNS": "200"})
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.stdout + res.stderr


def run_shell_block(block: Block) -> str:
    """Run every command of a shell block; what they printed, one after the other."""
    printed = []
    cmds = shell_commands(block)
    assert cmds, f"{block.id}: a 'run' shell block without a command"
    for c in cmds:
        assert c.argv[0] == "trustuav", f"{block.id}: only trustuav commands run here, got {c.line!r}"
        code, text = run_cli(c.argv[1:])
        want = 2 if c.expected.lstrip().startswith("error:") else 0
        assert code == want, f"{block.id}: `{c.line}` exited {code}, the docs imply {want}:\n{text[-3000:]}"
        problems = compare_numbers(c.expected, text)
        assert not problems, f"{block.id}: `{c.line}`: {problems[0]}\nit printed:\n{text[-3000:]}"
        printed.append(text)
    return "\n".join(printed)


def run_python_block(block: Block) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(block.text, block.id, "exec"), {"__name__": "__doc_block__"})
    return buf.getvalue()


# --------------------------------------------------------------------------- TOML blocks
MISSION_BASE = 'name = "doc"\ninitial_fcm = "G3"\nduration = 60.0\n'


def load_toml_block(block: Block, folder: Path) -> None:
    """Load a TOML block as the file it shows (``as=``); raises when it does not load."""
    kind = block.attrs.get("as")
    path = folder / "block.toml"
    if kind == "aircraft":
        import trustuav as tu

        path.write_text(block.text, encoding="utf-8")
        assert tu.load_aircraft(path) == tu.Aircraft.default(), f"{block.id}: not the shipped aircraft"
    elif kind == "controllers":
        import trustuav as tu

        path.write_text(block.text, encoding="utf-8")
        cs = tu.load_controllers(path)
        paper = tu.paper_controllers()
        shown = [n for n in cs if n in paper]
        assert shown, f"{block.id}: names none of the paper's gains"
        for n in shown:  # what the block shows of the paper's gains is the paper's
            np.testing.assert_array_equal(cs[n].gain, paper[n].gain, err_msg=f"{block.id}: {n}")
    elif kind == "sweep":
        from trustuav.sweep import plan

        path.write_text(block.text, encoding="utf-8")
        plan(path)
    elif kind in ("mission", "instructions", "uncertainty"):
        from trustuav.supervisor import load_mission

        # a fragment (instructions, an [uncertainty] table) goes into the smallest mission
        path.write_text(block.text if kind == "mission" else MISSION_BASE + block.text, encoding="utf-8")
        load_mission(path)
    else:
        raise AssertionError(f'{block.id}: a toml block runs as="aircraft|controllers|sweep|mission|…"')


# --------------------------------------------------------------------------- the library's numbers
def _poles_text(ps) -> str:
    out = []
    for p in ps:
        p = complex(p)
        if p.imag > 0:
            out.append(f"{p.real:g} ± {p.imag:g}j")
        elif p.imag == 0:
            out.append(f"{p.real:g}")
    return ", ".join(out)


def _reference_and_x0() -> str:
    import trustuav as tu

    x, u = tu.paper_reference()
    return f"{list(x)} {list(u)} {list(tu.paper_x0())}"


def _printed_A_B() -> str:
    import trustuav as tu

    pv = tu.paper_values()
    A, B = np.asarray(pv["linear_model"]["A"]), np.asarray(pv["linear_model"]["B"])
    return "\n".join(f"{list(A[i])} {list(B[i])}" for i in range(4))


def _printed_gains() -> str:
    import trustuav as tu

    cs = tu.paper_values()["controllers"]
    return "\n".join(f"{n} {cs[n]['gain']} {_poles_text(cs[n]['poles'])}" for n in ("G1", "G2", "G3", "G4"))


def _f_ref() -> str:
    import trustuav as tu

    return str(tu.linearize(tu.load_aircraft(), *tu.paper_reference()).f_ref.tolist())


def _printed_eq23() -> str:
    import trustuav as tu

    s = tu.paper_values()["eq23"]["sigma_max"]
    return " ".join(str(s[n]) for n in ("G1", "G3", "G4"))


def _fig10() -> str:
    from trustuav.paper.reproduce import FIG10_INITIAL_CONDITIONS

    return str(list(FIG10_INITIAL_CONDITIONS.values()))


def _drag_polar() -> str:
    text = (ROOT / "src" / "trustuav" / "data" / "langelaan-mav.toml").read_text(encoding="utf-8")
    return str(_toml().loads(text)["aerodynamics"]["drag_polar"])


def _toml():
    if sys.version_info >= (3, 11):
        import tomllib

        return tomllib
    import tomli

    return tomli


OUTPUTS = {
    "drag-polar": _drag_polar,
    "reference": _reference_and_x0,
    "printed-A-B": _printed_A_B,
    "printed-gains": _printed_gains,
    "f-ref": _f_ref,
    "printed-eq23": _printed_eq23,
    "fig10-x0": _fig10,
}
"""What an ``<!-- test: output of="NAME" -->`` block is compared with."""


# --------------------------------------------------------------------------- the tests
def _output_after(block: Block) -> Block | None:
    """The ``output`` block that directly follows ``block`` in its file, if any."""
    same = [b for b in BLOCKS if b.path == block.path]
    k = same.index(block)
    if k + 1 < len(same) and same[k + 1].kind == "output" and "of" not in same[k + 1].attrs:
        return same[k + 1]
    return None


RUN = [b for b in BLOCKS if b.kind == "run" and not b.mark_error]


@pytest.mark.parametrize(
    "block", [pytest.param(b, id=b.id, marks=[pytest.mark.slow] if b.slow else []) for b in RUN]
)
def test_block_runs_and_prints_what_the_docs_show(block, docs_dir):
    if block.lang in SHELLS:
        printed = run_shell_block(block)
    elif block.lang == "python":
        printed = run_python_block(block)
    elif block.lang == "toml":
        load_toml_block(block, docs_dir)
        printed = ""
    else:
        raise AssertionError(
            f"{block.id}: a '{block.lang or 'plain'}' block cannot run; mark it skip or output"
        )
    shown = _output_after(block)
    if shown is not None:
        problems = compare_numbers(shown.text, printed)
        assert not problems, f"{shown.id}: {problems[0]}\nit printed:\n{printed[-3000:]}"


@pytest.mark.parametrize(
    "block", [pytest.param(b, id=b.id) for b in BLOCKS if b.kind == "output" and "of" in b.attrs]
)
def test_output_block_holds_the_librarys_numbers(block):
    assert block.attrs["of"] in OUTPUTS, f"{block.id}: no output named {block.attrs['of']!r}"
    problems = compare_numbers(block.text, OUTPUTS[block.attrs["of"]]())
    assert not problems, f"{block.id}: {problems[0]}"


def test_every_block_is_marked():
    """Every fenced block of README.md and docs/*.md says whether it runs (and how), or why not."""
    assert len(DOCS) >= 6 and BLOCKS
    bad = [f"{b.id}: unmarked ({b.lang or 'plain'} block)" for b in BLOCKS if b.kind is None]
    bad += [f"{b.id}: {b.mark_error}" for b in BLOCKS if b.mark_error]
    for b in BLOCKS:
        if b.kind == "output" and "of" not in b.attrs:
            same = [c for c in BLOCKS if c.path == b.path]
            prev = same[same.index(b) - 1] if same.index(b) else None
            if prev is None or prev.kind != "run":
                bad.append(f"{b.id}: an output block follows no run block")
    assert not bad, "\n".join(bad)


def test_the_entry_point_is_the_app_the_blocks_run(tmp_path):
    """The blocks run ``trustuav.cli.app`` in-process; the installed command is that app."""
    exe = Path(sys.executable).with_name("trustuav")
    if not exe.is_file():
        pytest.skip(f"no trustuav command beside {sys.executable}")
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    code, text = run_cli(["--version"])
    assert r.returncode == code == 0 and r.stdout.strip() == text.strip()


def test_verify_switches_pairs_children_with_times_as_the_docs_say(controllers, x0):
    """README and the docstring: switch i is parent → children[i] at t_d[i], zipped, not a grid."""
    import trustuav as tu

    vs = tu.verify_switches(controllers["G3"], [controllers["G1"], controllers["G4"]], x0, t_d=[1.0, 6.0])
    assert [(v.child, v.t_d) for v in vs] == [("G1", 1.0), ("G4", 6.0)]
    one = tu.verify_switch(controllers["G3"], controllers["G4"], x0, 6.0)
    np.testing.assert_allclose(vs[1].x_dp, one.x_dp, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- the harness itself
def test_numbers_are_compared_to_their_printed_precision():
    assert compare_numbers("σ = 0.1735", "0.17354429769507176") == []
    assert compare_numbers("σ = 0.1735", "0.17364") != []  # off in the last printed digit
    assert compare_numbers("γ = −0.0447", "-0.04471") == []
    assert compare_numbers("γ = −0.0447", "0.04471") != []  # the sign counts
    assert compare_numbers("−5 ± 5.5j", "-5.0000001 5.4999999") == []
    assert compare_numbers("0.1723·C_L⁴ − 0.3161·C_L³", "0.1723, -0.3161") == []  # a formula's minus
    assert compare_numbers("0.1723·C_L⁴ − 0.3161·C_L³", "0.1723, 0.3161") != []
    assert compare_numbers("G3 at 3.15 s", "3.15") == []  # G3 is a name
    assert compare_numbers("a residual 8.9e-18", "2.3e-9") != []
    assert compare_numbers("a residual 8.9e-18", "2.3e-14") == []  # noise below 1e-10
    assert compare_numbers("a distance 0.00002", "2.3e-14") != []  # not written as noise
    assert compare_numbers("1.0, 2.0, ...", "2.0 1.0") != []  # in order
    assert compare_numbers("1.0, ..., 3.0", "1.0 2.0 3.0") == []


def test_unmarked_and_badly_marked_blocks_are_found(tmp_path):
    text = (
        "```sh\ntrustuav aux\n```\n\n"
        "<!-- test: skip -->\n```\nx\n```\n"
        '<!-- test: skip reason="a picture" -->\n\n```\ny\n```\n'
        "<!-- test: rnu -->\n```python\npass\n```\n"
        '  <!-- test: run slow -->\n  ```sh\n  $ trustuav trim --gamma 0\n  {"state": [1.5]}\n  ```\n'
    )
    bs = parse_blocks(text, ROOT / "x.md")
    assert [b.kind for b in bs] == [None, "skip", "skip", "rnu", "run"]
    assert [b.mark_error is None for b in bs] == [True, False, True, False, True]
    assert bs[4].slow and bs[2].attrs["reason"] == "a picture"
    (c,) = shell_commands(bs[4])
    assert c.argv == ["trustuav", "trim", "--gamma", "0"] and numbers(c.expected)[0].value == 1.5


def test_prompt_blocks_pair_commands_with_their_output():
    b = Block(
        ROOT / "x.md",
        1,
        "sh",
        "$ trustuav a --x 1   # note\nout 1.5\nout 2\n\n$ trustuav b \\\n  --y 2\nerror: 3",
    )
    cs = shell_commands(b)
    assert [c.argv for c in cs] == [["trustuav", "a", "--x", "1"], ["trustuav", "b", "--y", "2"]]
    assert [c.expected for c in cs] == ["out 1.5\nout 2", "error: 3"]


def test_numbers_of_json_and_words():
    got = [n.value for n in numbers('{"t": [5.0, 10.0], "x": [[...4]], "G1": 8.9e-18, "eq. 23"}')]
    assert got == [5.0, 10.0, 8.9e-18, 23.0]
    assert not math.isnan(numbers("0.5")[0].tol) and numbers("0.50")[0].tol == pytest.approx(0.005)
