"""The tutorial notebook runs: every code cell of ``docs/tutorial.ipynb``, in order, in one namespace.

No Jupyter is needed: the notebook is nbformat 4 JSON, read with :mod:`json`, and its code cells
are executed with plain ``exec`` (matplotlib on the Agg backend, in a temporary folder), as a
reader running it top to bottom would. The numba kernels compile on first use, so a cold cache
makes this test take about 30 s; a warm one a few seconds.
"""

from __future__ import annotations

import ast
import json
import re
import tempfile
from pathlib import Path

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "tutorial.ipynb"


def _notebook() -> dict:
    return json.loads(NOTEBOOK.read_text(encoding="utf-8"))


def _source(cell: dict) -> str:
    src = cell["source"]
    return "".join(src) if isinstance(src, list) else src


def test_notebook_is_nbformat_4():
    nb = _notebook()
    assert nb["nbformat"] == 4 and isinstance(nb["metadata"], dict)
    kinds = [c["cell_type"] for c in nb["cells"]]
    assert set(kinds) == {"markdown", "code"} and kinds[0] == "markdown"
    for cell in nb["cells"]:
        assert {"cell_type", "metadata", "source"} <= set(cell)
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None, "commit the notebook without outputs"
            ast.parse(_source(cell))  # plain Python: no magics


def test_notebook_links_resolve():
    bad = []
    for cell in _notebook()["cells"]:
        if cell["cell_type"] != "markdown":
            continue
        for target in re.findall(r"\]\(([^)\s]+)\)", _source(cell)):
            file = target.partition("#")[0]
            if file and not re.match(r"[a-z]+:", file) and not (NOTEBOOK.parent / file).exists():
                bad.append(target)
    assert not bad, f"broken links in docs/tutorial.ipynb: {bad}"


def test_every_code_cell_runs_in_order(tmp_path, monkeypatch):
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the notebook's mkdtemp() lands here
    namespace: dict = {"__name__": "__main__"}
    cells = [c for c in _notebook()["cells"] if c["cell_type"] == "code"]
    assert len(cells) >= 6
    try:
        for i, cell in enumerate(cells):
            code = compile(_source(cell), f"docs/tutorial.ipynb, code cell {i + 1}", "exec")
            exec(code, namespace)  # noqa: S102  # the notebook's own code, as a reader runs it
    finally:
        plt.close("all")
    assert namespace["checked"].ok
    assert (Path(namespace["folder"]) / "wait.png").stat().st_size > 0
    table = namespace["table"]
    assert list(table.columns) == ["RP", "RPMP 400 m"]
    assert table.loc["w_pick_m", "RP"] == 0 and table.loc["w_pick_m", "RPMP 400 m"] > 0
    assert str(tmp_path) in str(namespace["run_dir"])


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__, "-q"])
