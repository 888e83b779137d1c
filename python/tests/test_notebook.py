"""examples/paper.ipynb is stored without outputs and runs top to bottom in a python3 kernel
(with the parameters cell cut down to 2 trials of 10 iterations), producing the table next to
the paper's and Figure 3 as an image."""

import base64

import jupyter_client.kernelspec
import nbformat
import pytest
from jupyter_client import KernelManager
from nbclient import NotebookClient

from test_planner_experiment import REPO

NOTEBOOK = REPO / "examples" / "paper.ipynb"
PAPER_PARAMETERS = "TRIALS = 30\nITERATIONS = 100\nSEED = 0"
CI_PARAMETERS = "TRIALS = 2\nITERATIONS = 10\nSEED = 0"


def read():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    return nb


def test_the_stored_notebook_has_no_outputs():
    nb = read()
    assert nb.nbformat == 4
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "no code cells"
    for c in code:
        assert c.outputs == [], c.source
        assert c.execution_count is None, c.source
    for c in nb.cells:
        assert set(c.metadata) <= {"tags"}, (c.metadata, c.source)
    assert "widgets" not in nb.metadata
    assert nb.metadata.kernelspec.name == "python3"
    # the file is exactly what nbformat writes (as Jupyter saves it: no hand-typed JSON)
    assert NOTEBOOK.read_text() == nbformat.writes(nb) + "\n"


def test_the_first_code_cell_is_the_parameters_cell_of_the_papers_protocol():
    nb = read()
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert first.metadata.get("tags") == ["parameters"]
    assert first.source == PAPER_PARAMETERS
    sources = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert "uibo.run_experiment(trials=TRIALS, iterations=ITERATIONS, seed=SEED)" in sources
    assert "uibo.plot.figure3(res" in sources


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    specs = jupyter_client.kernelspec.find_kernel_specs()
    assert "python3" in specs, f"no python3 kernel (ipykernel installed?): {specs}"
    nb = read()
    first = next(c for c in nb.cells if c.cell_type == "code")
    first.source = CI_PARAMETERS
    cwd = tmp_path_factory.mktemp("notebook")
    # The kernel listens on loopback only (jupyter_client's default, made explicit); the
    # notebook needs no network.
    km = KernelManager(kernel_name="python3", ip="127.0.0.1")
    client = NotebookClient(
        nb, km=km, timeout=300, startup_timeout=120, kernel_name="python3",
        allow_errors=False, resources={"metadata": {"path": str(cwd)}},
    )
    client.execute()
    assert km.ip == "127.0.0.1"
    return nb


def outputs(nb, cell_id):
    (cell,) = [c for c in nb.cells if c.get("id") == cell_id]
    return cell.outputs


def test_the_notebook_runs_and_shows_the_table_next_to_the_papers(executed):
    code = [c for c in executed.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    for c in code:
        assert all(o.output_type != "error" for o in c.outputs), c.source
    (table,) = [o for o in outputs(executed, "table") if o.output_type == "execute_result"]
    html = table.data["text/html"]
    assert "<table" in html
    for method in ["BO-DUCB", "UBO-DUCB", "UIBO-DUCB", "BO-ES", "UBO-ES", "UIBO-ES"]:
        assert method in html, method
    for text in ["RMSE", "WRMSE", "distance", "relative vibration", "ours", "paper",
                 "16.12 ± 2.04", "0.38 ± 0.05"]:
        assert text in html, text
    plain = table.data["text/plain"]
    assert "UIBO-ES" in plain


def test_the_notebook_draws_figure_3(executed):
    images = [o for o in outputs(executed, "figure")
              if o.output_type in ("execute_result", "display_data") and "image/png" in o.data]
    assert len(images) == 1
    png = base64.b64decode(images[0].data["image/png"])
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
