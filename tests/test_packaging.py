"""The wheel a course installs: built from the checkout, installed (not editable) into a fresh venv outside
the repository, and used as a student would: a short training run, the audit and a regret solve."""

import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

USE = """
import pathlib, minirt
from minirt import regret
assert "site-packages" in minirt.__file__, minirt.__file__
net = minirt.PipelinedMLP(obs_dim=4, out_dim=2, num_layers=3, skip="proj-from-obs")
assert minirt.audit(net).ok
mdp = regret.sticky_guessing(num_states=2, p=0.9)
print("regret", regret.delay_regret(mdp, 1))
from minirt import results
assert results.RESULTS_DIR is None
try:
    results.load_results("minigrid_small")
except ValueError as e:
    assert "results_dir" in str(e)
"""


def test_the_wheel_installs_and_runs_outside_the_repository(tmp_path):
    source = tmp_path / "source"  # a copy: setuptools writes build/ and *.egg-info/ beside the sources
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".git", ".venv", "_build", "runs", "results",
                                                                "notebooks", "build", "*.egg-info"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "--wheel-dir", str(tmp_path / "dist"), str(source)], check=True, cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("minirt-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for module in ("minirt/__main__.py", "minirt/rl/ppo.py", "minirt/rl/sac.py", "minirt/rl/common.py"):
        assert module in names, module
    env = tmp_path / "fresh"
    venv.create(env, with_pip=True)
    python = env / "bin" / "python"
    # the dependencies (torch, gymnasium, ...) come from this interpreter's site-packages, as a plain path:
    # its .pth files, the editable install of the checkout among them, are not processed there
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)], check=True,
                   cwd=tmp_path)
    out = subprocess.run([python, "-c", USE], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("regret ")
    train = subprocess.run([python, "-m", "minirt", "train", "--algo", "ppo", "--env", "MinAtar/Breakout-v0",
                            "--steps", "64", "--num-envs", "4", "--num-steps", "8", "--hidden", "16",
                            "--channels", "4", "8", "8", "--out", str(tmp_path / "run"), "--no-progress"],
                           capture_output=True, text=True, cwd=tmp_path)
    assert train.returncode == 0, train.stderr
    assert (tmp_path / "run" / "metrics.csv").exists() and (tmp_path / "run" / "provenance.json").exists()


def test_the_repository_address_comes_from_config_only():
    """_config.yml's repository.url is the one address: the launch buttons read it, the book's pages write
    @REPOSITORY@ (book/_ext puts it in), and each notebook's first cell clones exactly it."""
    import json
    import re

    import yaml

    url = yaml.safe_load((ROOT / "_config.yml").read_text())["repository"]["url"]
    pattern = re.compile(r"https://github\.com/minirt/\S*|git\+https://\S+")
    for page in [*(ROOT / "book").glob("*.md"), ROOT / "README.md"]:
        for found in pattern.findall(page.read_text()):
            assert found.rstrip(").,`'\"") == url, (page.name, found)
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        source = "".join(c["source"] if isinstance(c["source"], str) else "".join(c["source"])
                         for c in cells if c["cell_type"] == "code")
        clones = re.findall(r"git clone -q --depth 1 (\S+)", source)
        assert clones and set(clones) == {url}, nb.name


def _imported_after(statement: str) -> set[str]:
    """The top-level packages a fresh interpreter holds after running ``statement``."""
    code = f"import sys\n{statement}\nprint(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return set(done.stdout.split())


@pytest.mark.parametrize("statement", ["import minirt", "import minirt.regret", "import minirt.dag",
                                       "from minirt import PipelineDAG, regret, timing"])
def test_the_exact_modules_cost_numpy_not_torch_gymnasium_or_matplotlib(statement):
    loaded = _imported_after(statement)
    assert "minirt" in loaded and not loaded & {"torch", "gymnasium", "matplotlib"}


def test_the_public_names_load_when_first_used():
    import minirt

    for name in minirt.__all__:
        assert getattr(minirt, name) is not None
    assert set(minirt.__all__) <= set(dir(minirt))
    assert minirt.PipelinedMLP is minirt.nets.PipelinedMLP and minirt.speedup.METHODS
    with pytest.raises(AttributeError, match="no attribute 'PipelinedRNN'"):
        minirt.PipelinedRNN
    assert "torch" in _imported_after("import minirt; minirt.PipelinedMLP")


@pytest.mark.parametrize("first", ["import minirt.audit", "from minirt.audit import audit", "import minirt.rl.ppo",
                                   "import minirt"])
def test_minirt_audit_is_the_function_however_the_module_was_loaded(first):
    import subprocess
    import sys

    code = f"{first}\nimport minirt\nimport minirt.audit as m\nprint(callable(minirt.audit), minirt.audit is m)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.split() == ["True", "True"]
