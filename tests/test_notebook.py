"""``examples/walkthrough.ipynb`` runs from top to bottom, and what it prints is the library's.

The notebook executes in a Jupyter kernel that runs this interpreter (``sys.executable``, the
project's ``.venv`` under ``make test``): the test writes a kernel spec of its own into a
temporary folder and puts that folder first on ``JUPYTER_PATH``, so neither a kernel spec the
user installed nor the ``python`` on ``PATH`` decides which Python runs it. The notebook is kept
without outputs (``test_notebook_is_saved_without_outputs``).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "walkthrough.ipynb"
KERNEL = "trustuav-tests"


def test_notebook_is_saved_without_outputs():
    """Saved stripped: no outputs, no execution counts (the repository stays small)."""
    nb = json.loads(NOTEBOOK.read_text(encoding="utf-8"))
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert len(code) >= 6
    assert all(c.get("outputs") == [] and c.get("execution_count") is None for c in code)
    tags = {t for c in code for t in c.get("metadata", {}).get("tags", [])}
    assert {"table1", "eq23"} <= tags  # the cells the slow test reads


def _kernel_here(folder: Path, monkeypatch) -> str:
    """A kernel spec that runs this interpreter, first on the Jupyter path."""
    spec = folder / "kernels" / KERNEL
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    spec.joinpath("kernel.json").write_text(
        json.dumps({"argv": argv, "display_name": "trustuav tests", "language": "python"}), encoding="utf-8"
    )
    monkeypatch.setenv("JUPYTER_PATH", str(folder))
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's own inline backend draws the figure
    return KERNEL


def _printed(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def _tagged(nb, tag: str):
    (cell,) = [c for c in nb.cells if tag in c.get("metadata", {}).get("tags", [])]
    return cell


@pytest.mark.slow
def test_walkthrough_runs_and_prints_the_librarys_numbers(tmp_path, monkeypatch, aircraft, controllers, x0):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    from jupyter_client.kernelspec import KernelSpecManager

    import trustuav as tu

    kernel = _kernel_here(tmp_path / "jupyter", monkeypatch)
    assert KernelSpecManager().get_kernel_spec(kernel).argv[0] == sys.executable

    nb = nbformat.read(NOTEBOOK, as_version=4)
    work = tmp_path / "run"
    work.mkdir()
    client = nbclient.NotebookClient(
        nb, kernel_name=kernel, timeout=600, resources={"metadata": {"path": str(work)}}
    )
    client.execute()  # raises CellExecutionError at the first cell that fails

    # eq. 23 as the notebook prints it, against the library's transcription in this process
    tr = tu.transcription({n: controllers[n] for n in ("G1", "G3", "G4")}, x0, t_d=3.0)
    printed = dict(
        re.findall(r"sigma_max\((G\d)\) at t_d = 3 s: ours (\d+\.\d{4})", _printed(_tagged(nb, "eq23")))
    )
    assert set(printed) == {"G1", "G3", "G4"}
    for name, text in printed.items():
        assert float(text) == pytest.approx(tr.sigma_max[name], abs=5.1e-5), name
    assert f"parent: {tr.parent}" in _printed(_tagged(nb, "eq23"))

    # Table 1 (V_a and gamma of each gain) against the library's auxiliary equilibria
    rows = re.findall(
        r"^(G\d) .*? (\d+\.\d{4}) +([+-]\d\.\d{5})  (\w+)", _printed(_tagged(nb, "table1")), re.M
    )
    assert [r[0] for r in rows] == ["G1", "G2", "G3", "G4"]
    for name, V_a, gamma, mode in rows:
        f = tu.auxiliary_equilibrium(controllers[name])
        assert float(V_a) == pytest.approx(f.state[0], abs=5.1e-5)
        assert float(gamma) == pytest.approx(f.gamma, abs=5.1e-6)
        assert mode == f.fcm

    # the figure is drawn
    pictures = [o for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(pictures) == 1
