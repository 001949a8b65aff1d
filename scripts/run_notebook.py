"""Run a notebook's code cells headless: in order, in one namespace, from the notebook's own folder
(where Jupyter starts its kernel), so that it is checked as a user runs it, not from the repository
root.

Usage: python scripts/run_notebook.py NOTEBOOK
The environment is passed on as it is (e.g. the figures notebook's FIGURES_RESULTS). Prints what the
cells print; exits 1 with the traceback of the first cell that raises (the figures notebook's last
cell raises when it drew no figure), 2 on a usage error. Needs no Jupyter: the cells run in this
interpreter, matplotlib without a display (MPLBACKEND=Agg unless set).
"""

import json
import os
import sys
import traceback
from pathlib import Path

USAGE = "usage: python scripts/run_notebook.py NOTEBOOK"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print(USAGE, file=sys.stderr)
        return 2
    notebook = Path(args[0]).resolve()
    cells = json.loads(notebook.read_text())["cells"]
    cells = [c for c in cells if c["cell_type"] == "code"]
    os.environ.setdefault("MPLBACKEND", "Agg")
    os.chdir(notebook.parent)
    namespace = {"__name__": "__main__"}
    for number, cell in enumerate(cells, start=1):
        name = f"{notebook.name}, code cell {number} of {len(cells)}"
        code = compile("".join(cell["source"]), name, "exec")
        try:
            exec(code, namespace)  # noqa: S102  (running the cells is the point)
        except Exception:  # noqa: BLE001  (report the failing cell, then fail)
            traceback.print_exc()
            print(f"{name} failed", file=sys.stderr)
            return 1
    print(f"{notebook.name}: {len(cells)} code cells ran in {notebook.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
