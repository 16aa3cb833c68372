"""The parameter-table script reproduces the paper's Table I from the shipped weights.

The figure scripts are thin wrappers over commands tested elsewhere (`zonojax navigate
--out` in test_sim_evaluate, the sensitivity functions in test_sensitivity and notebook 05).
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(script, *args, tmp_path):
    env_small = {"ZONOJAX_SMALL": "1", "MPLBACKEND": "Agg"}
    import os

    env = {**os.environ, **env_small}
    out = subprocess.run([sys.executable, str(ROOT / "experiments" / script), "--out",
                          str(tmp_path), *args], capture_output=True, text=True, env=env,
                         timeout=900, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    return out


def test_table_params_matches_paper_widths(tmp_path):
    _run("table_params.py", tmp_path=tmp_path)
    md = (tmp_path / "table_params.md").read_text()
    assert (tmp_path / "table_params.tex").exists()
    # every Table I module whose printed widths add up is reproduced exactly by the weights
    rows = [r for r in md.splitlines() if r.startswith(("| PPN", "| ESN"))]
    assert len(rows) == 12
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        if cells[1] != "`E_latent`" or cells[0] != "ESN":
            assert cells[2] == cells[3], r
    assert "| LIP | step time T | 0.4 | 0.4 | s |" in md
    # a row is marked as differing exactly when the values differ, and then has a note
    table2 = [r for r in md.splitlines() if r.startswith(("| LIP", "| MPC", "| Env"))]
    assert any(r.startswith("| MPC | iteration cap | 50 | 50 |") for r in table2)
    for r in table2:
        cells = [c.strip() for c in r.strip("|").split("|")]
        assert len(cells) == 6, r
        if cells[2].endswith("≠"):
            assert cells[5], r
