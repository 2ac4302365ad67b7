"""Writes notebooks/*.ipynb from the cell sources in notebooks/src/*.py (outputs empty).

Cells in a source file are separated by lines '# %%' (code) or '# %% [markdown]'.
Run: python notebooks/build_notebooks.py
"""

from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent


def build(src: Path) -> None:
    cells = []
    kind, lines = None, []

    def flush():
        text = "\n".join(lines).strip("\n")
        if kind is None or not text:
            return
        if kind == "markdown":
            text = "\n".join(line[2:] if line.startswith("# ") else line.lstrip("#")
                             for line in text.splitlines())
            cells.append(nbformat.v4.new_markdown_cell(text))
        else:
            cells.append(nbformat.v4.new_code_cell(text))

    for line in src.read_text().splitlines():
        if line.startswith("# %%"):
            flush()
            kind = "markdown" if "[markdown]" in line else "code"
            lines = []
        else:
            lines.append(line)
    flush()
    notebook = nbformat.v4.new_notebook(cells=cells)
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                       "language": "python"}
    nbformat.write(notebook, HERE / f"{src.stem}.ipynb")


if __name__ == "__main__":
    for src in sorted((HERE / "src").glob("*.py")):
        build(src)
        print(f"wrote notebooks/{src.stem}.ipynb")
