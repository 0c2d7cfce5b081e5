"""``make lab``: JupyterLab from the venv serves the chapters, and a chapter's widget cell runs in its kernel.

The server is started headless as ``make lab`` starts it; the chapter is read through the REST API and
its cells are run in a kernel the server started, over the kernel's websocket (the Jupyter protocol)."""

import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAB = Path(sys.executable).with_name("jupyter-lab")


def api(base, path, token, method="GET", body=None):
    request = urllib.request.Request(f"{base}{path}", method=method, data=None if body is None else json.dumps(body).encode(),
                                     headers={"Authorization": f"token {token}", "Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=30) as answer:
        return json.loads(answer.read() or b"null")


def run_code(ws, code: str, timeout: float = 120) -> list[dict]:
    """Execute ``code`` in the kernel behind ``ws``; the iopub messages it produced."""
    msg_id = uuid.uuid4().hex
    ws.send(json.dumps({"header": {"msg_id": msg_id, "msg_type": "execute_request", "username": "test",
                                   "session": uuid.uuid4().hex, "version": "5.3"},
                        "parent_header": {}, "metadata": {}, "channel": "shell",
                        "content": {"code": code, "silent": False, "store_history": False, "user_expressions": {},
                                    "allow_stdin": False, "stop_on_error": True}}))
    out, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = json.loads(ws.recv())
        if msg.get("parent_header", {}).get("msg_id") != msg_id:
            continue
        if msg["channel"] == "iopub":
            out.append(msg)
            if msg["msg_type"] == "status" and msg["content"]["execution_state"] == "idle":
                return out
    raise TimeoutError(code[:60])


@pytest.mark.skipif(not LAB.exists(), reason="jupyter-lab is not installed in this environment")
def test_make_lab_serves_the_chapters_and_runs_a_widget_cell(clean_copy, tmp_path):
    """The README's ``make lab LAB_ARGS=...`` line, as written, in a clean copy: the server it starts
    (on the port it asks for, or the next free one, as Jupyter does) is found from the address it prints."""
    import re
    import threading

    import websocket

    from conftest import shell_commands, shell_environment

    (command,) = [c for c in shell_commands(ROOT / "README.md") if c.startswith("make lab LAB_ARGS=")]
    env_dir = tmp_path / "jupyter"
    server = subprocess.Popen(["bash", "-c", f"exec {command}"], cwd=clean_copy, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, start_new_session=True,
                              env={**shell_environment(clean_copy), "JUPYTER_RUNTIME_DIR": str(env_dir)})
    found, lines = [], []

    def read():
        for line in server.stdout:
            lines.append(line)
            address = re.search(r"http://(?:127\.0\.0\.1|localhost):(\d+)/lab\?token=(\w+)", line)
            if address and not found:
                found.append(address.groups())

    threading.Thread(target=read, daemon=True).start()
    for _ in range(240):
        if found or server.poll() is not None:
            break
        time.sleep(0.5)
    if not found:
        os.killpg(server.pid, 15)
        raise AssertionError("make lab printed no address:\n" + "".join(lines[-30:]))
    port, token = int(found[0][0]), found[0][1]
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(240):
            try:
                api(base, "/api/status", token)
                break
            except OSError:
                assert server.poll() is None, "jupyter-lab exited"
                time.sleep(0.5)
        specs = api(base, "/api/kernelspecs", token)["kernelspecs"]
        assert specs["python3"]["spec"]["display_name"] == "minirt"  # the project's kernel, by its name
        names = {c["name"] for c in api(base, "/api/contents", token)["content"]}
        assert {"01_pipelining.ipynb", "02_delay_regret.ipynb"} <= names
        chapter = api(base, "/api/contents/01_pipelining.ipynb", token)["content"]
        assert chapter["metadata"]["kernelspec"]["name"] == "python3"
        kernel = api(base, "/api/kernels", token, "POST", {"name": "python3"})
        ws = websocket.create_connection(f"ws://127.0.0.1:{port}/api/kernels/{kernel['id']}/channels?token={token}",
                                         timeout=120)
        try:
            (exe,) = [m["content"]["text"] for m in run_code(ws, "import sys; print(sys.executable)")
                      if m["msg_type"] == "stream"]
            assert Path(exe.strip()).resolve() == Path(sys.executable).resolve()  # the project's venv
            cells = ["".join(c["source"]) for c in chapter["cells"] if c["cell_type"] == "code"]
            setup = next(i for i, c in enumerate(cells) if c.startswith("import") and "use_style()" in c)
            widget = next(i for i, c in enumerate(cells) if "widgets.interactive(" in c)
            for code in cells[setup:widget + 1]:  # as Run All reaches the widget: the cells it builds on first
                msgs = run_code(ws, code)
                errors = [m["content"] for m in msgs if m["msg_type"] == "error"]
                assert not errors, errors
            views = [m for m in msgs if m["msg_type"] == "display_data"
                     and "application/vnd.jupyter.widget-view+json" in m["content"]["data"]]
            assert views, "the widget cell displayed no widget"
        finally:
            ws.close()
    finally:
        os.killpg(server.pid, 15)  # make and the server it started
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, 9)
        shutil.rmtree(env_dir, ignore_errors=True)
