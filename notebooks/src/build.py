"""Build the notebooks from their cell sources: ``python notebooks/src/build.py``.

Notebooks are committed without outputs; each ``*.py`` here holds cells separated by
``# %% [markdown]`` / ``# %%`` markers (the "percent" format).
"""

import hashlib
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent


def cells_from_percent(text: str):
    cells, kind, buf = [], None, []

    def flush():
        if kind is None:
            return
        src = "\n".join(buf).strip("\n")
        if kind == "markdown":
            src = "\n".join(line[2:] if line.startswith("# ") else line.lstrip("#")
                            for line in src.splitlines())
            cells.append(nbformat.v4.new_markdown_cell(src))
        else:
            cells.append(nbformat.v4.new_code_cell(src))

    for line in text.splitlines():
        if line.startswith("# %%"):
            flush()
            kind, buf = ("markdown" if "[markdown]" in line else "code"), []
        else:
            buf.append(line)
    flush()
    return cells


def main():
    for src in sorted(HERE.glob("[0-9]*.py")):
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                     "language": "python"}
        nb.cells = cells_from_percent(src.read_text())
        for i, cell in enumerate(nb.cells):  # stable ids: rebuilding changes only edited cells
            cell.id = hashlib.sha1(f"{src.stem}/{i}/{cell.source}".encode()).hexdigest()[:8]
        out = HERE.parent / (src.stem + ".ipynb")
        nbformat.write(nb, out)
        print("wrote", out)


if __name__ == "__main__":
    main()
