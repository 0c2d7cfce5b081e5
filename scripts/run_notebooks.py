"""Execute notebooks in quick mode and store their outputs (and widget state) in place.

    python scripts/run_notebooks.py notebooks/*.ipynb
"""
import os
import sys
import time
from pathlib import Path

import nbformat
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

from minirt.checks import atomic_write


def run(path: Path) -> float:
    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    # IPC sockets instead of TCP ports: no port races with other processes on the machine
    # (an absolute socket path: the kernel runs in the notebook's folder)
    km = KernelManager(kernel_name="python3", transport="ipc", ip=f"/tmp/minirt-kernel-{os.getpid()}")
    NotebookClient(nb, km=km, timeout=int(os.environ.get("MINIRT_CELL_TIMEOUT", "600")), store_widget_state=True,
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    elapsed = time.perf_counter() - start
    with atomic_write(path, encoding="utf-8") as f:  # never leave a half-written notebook
        nbformat.write(nb, f)
    return elapsed


if __name__ == "__main__":
    os.environ.setdefault("MINIRT_QUICK", "1")
    os.environ.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    for name in sys.argv[1:]:
        print(f"{name}: executed in {run(Path(name)):.1f} s", flush=True)
