"""Every notebook runs top to bottom (small settings: ZONOJAX_SMALL=1)."""

from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
# Notebooks that compile the same programs as a test module run on that module's xdist
# worker, one after the other (`pytest -n 2 --dist loadgroup`, as .ci/run), so that the
# second reuses the first's programs from the suite's compilation cache instead of both
# compiling them at once: 03 and 05 solve the 4-slot example problem as test_sensitivity.py
# does, 06 plans as test_fullorder_plans.py does, 07 evaluates the planner loss of batches of
# 16 as test_learn_shipped.py does.
GROUPS = {"03_esn_mpc": "sensitivity", "05_sensitivity": "sensitivity",
          "06_full_order": "fullorder_plans", "07_learning": "learn_shipped"}


def _param(path):
    group = GROUPS.get(path.stem)
    marks = [pytest.mark.xdist_group(group)] if group else []
    return pytest.param(path, marks=marks, id=path.stem)


def test_notebooks_exist():
    assert NOTEBOOKS, "no notebooks found"
    assert set(GROUPS) <= {p.stem for p in NOTEBOOKS}, "GROUPS names a missing notebook"


@pytest.mark.slow
@pytest.mark.parametrize("path", [_param(p) for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("ZONOJAX_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
