"""scripts/nbval.py: a CPU kernel set that this CPU lacks is left out with a note (torch would run another
set under its name), and nothing runnable at all is one error line; the passes themselves run in make nbval."""
import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# loaded from its path: the name nbval is the nbval package's
_spec = importlib.util.spec_from_file_location("nbval_script", ROOT / "scripts" / "nbval.py")
nbval_script = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(nbval_script)


def test_a_capability_the_cpu_lacks_is_left_out(monkeypatch, capsys):
    runs = []
    monkeypatch.setattr(nbval_script, "reported", lambda c: "DEFAULT" if c == "avx2" else c.upper())

    class Done:
        def __init__(self, command, env, **kwargs):
            runs.append(env["ATEN_CPU_CAPABILITY"])

        def wait(self):
            return 0

    monkeypatch.setattr(nbval_script.subprocess, "Popen", Done)
    assert nbval_script.main(["default", "avx2", "--", "notebooks/none.ipynb"]) == 0
    assert runs == ["default"]
    assert "ATEN_CPU_CAPABILITY=avx2 runs torch's DEFAULT kernels" in capsys.readouterr().err
    monkeypatch.setattr(nbval_script, "reported", lambda c: "DEFAULT")
    assert nbval_script.main(["avx2", "avx512"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("nbval.py: error: none of avx2, avx512")


def test_an_unknown_capability_is_one_error_line():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "nbval.py"), "sse9"], capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("nbval.py: error: capabilities must be some of")
