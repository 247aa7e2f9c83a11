"""The light install (``pip install crm-rl``) and its extras.

Without the deep track (Stable-Baselines3, PyTorch, pymunk) the tabular track still works, and
a deep feature raises :class:`crm.errors.MissingExtraError` naming the extra. A missing package
is simulated in a fresh interpreter by ``sys.modules[name] = None``, which makes its import fail
as if it were not installed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from crm._extras import require
from crm.errors import MissingExtraError

ROOT = Path(__file__).resolve().parents[1]
DEEP = ("torch", "stable_baselines3", "pymunk", "rich")
#: what ``pip install crm-rl`` leaves out: the deep track, the extra ``experiments`` and numba
#: (the extra ``fast``)
LIGHT = (*DEEP, "scipy", "pandas", "optuna", "rliable", "ray", "minigrid", "numba")


def _run_without(modules: tuple[str, ...], code: str) -> subprocess.CompletedProcess:
    prelude = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in modules)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)


def test_require_names_the_missing_modules_and_the_extra():
    require("numpy things", "light", "numpy")
    with pytest.raises(MissingExtraError, match=r'no_such_module_xyz.*pip install "crm-rl\[deep\]"'):
        require("a feature", "deep", "numpy", "no_such_module_xyz")


def test_tabular_track_works_without_the_deep_extra():
    proc = _run_without(DEEP, """
        import gymnasium as gym
        import crm, crm.crossproduct, crm.automaton, crm.label, crm.solve, crm.viz, crm.wrappers
        from crm.agents.tabular import CounterfactualQLearningAgent
        import gridworlds

        env = gym.make("gridworlds/Office-Coffee-v0")
        agent = CounterfactualQLearningAgent(env, seed=0)
        agent.learn(3, progress_bar=False)
        for name in ("torch", "stable_baselines3", "pymunk"):
            assert sys.modules[name] is None, name  # still blocked: nothing imported it
        print("ok", agent.num_timesteps > 0)
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split() == ["ok", "True"]


@pytest.mark.parametrize("code, extra, missing", [
    ("import crm.agents.sb3.dqn", "deep", "torch, stable_baselines3"),
    ("from crm.agents.sb3 import CounterfactualSAC", "deep", "torch, stable_baselines3"),
    ("import crm.experiments.runs", "deep", "torch, stable_baselines3"),
    ("from crm.experiments import sweep", "deep", "torch, stable_baselines3"),
    ("from crm.experiments import tune", "deep", "torch, stable_baselines3"),
    ("import gridworlds, gymnasium; gymnasium.make(gridworlds.puck.ENV_IDS[0])", "deep",
     "pymunk"),
])
def test_deep_features_name_the_extra(code, extra, missing):
    proc = _run_without(DEEP, f"""
        try:
            {code}
        except ImportError as err:
            print(type(err).__name__, "|", err)
        else:
            print("imported")
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]
    name, _, message = proc.stdout.strip().partition(" | ")
    assert name == "MissingExtraError", proc.stdout
    assert f"needs {missing}," in message and f'pip install "crm-rl[{extra}]"' in message


def test_extras_in_pyproject():
    """The base install is light; the README's set-up (``.[dev]``) still installs everything."""
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    base = " ".join(project["dependencies"])
    extras = project["optional-dependencies"]
    for heavy in ("torch", "stable-baselines3", "pymunk", "minigrid", "jupyterlab"):
        assert heavy not in base, f"{heavy} is in the light install"
    assert {"torch", "stable-baselines3", "pymunk"} <= {d.split(">")[0].split("=")[0]
                                                        for d in extras["deep"]}
    dev = " ".join(extras["dev"])
    assert "jupyterlab" in dev  # `jupyter lab notebooks/`, the notebooks README's command
    assert "numba" not in base and any(d.startswith("numba") for d in extras["fast"])
    for extra in ("deep", "minigrid", "experiments", "fast"):
        assert extra in dev.split("crm-rl[")[1].split("]")[0].split(","), extra


def test_jupyter_lab_is_installed_by_the_dev_setup():
    """After ``pip install -e ".[dev]"`` the notebooks README's ``jupyter lab`` command exists."""
    exe = Path(sys.executable).with_name("jupyter-lab")
    assert exe.is_file(), f'{exe} is missing: pip install -e ".[dev]" must install jupyterlab'

    proc = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip()[:1].isdigit(), proc.stderr


def test_the_command_line_runs_the_tabular_experiments_on_the_light_install(tmp_path):
    """``crm run office`` (and the other tabular experiments) need no deep module."""
    proc = _run_without(LIGHT, f"""
        import os
        os.environ["CRM_FAST"] = "1"
        from crm.experiments.cli import main

        out = {str(tmp_path)!r}
        assert main(["run", "office", "--seeds", "1", "--steps", "400", "--every", "200",
                     "--no-progress", "--out", out + "/office"]) == 0
        assert main(["run", "office-jair", "--seeds", "1", "--steps", "400", "--methods",
                     "ql,crm", "--experiments", "single", "--no-progress",
                     "--out", out + "/office-jair"]) == 0
        assert main(["run", "puck-rm", "--help"]) == 0  # the options show without the extra
        heavy = sorted(m for m in ("torch", "stable_baselines3", "scipy", "pandas", "optuna")
                       if sys.modules[m] is not None)
        print("ok", heavy)
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split()[-2:] == ["ok", "[]"], proc.stdout[-2000:]
    assert (tmp_path / "office" / "curves.csv").is_file()


@pytest.mark.parametrize("argv, command, missing", [
    (["run", "puck-rm", "--seeds", "1"], "crm run puck-rm",
     "torch, stable_baselines3, scipy"),
    (["run", "puck-crm", "--report-only"], "crm run puck-crm",
     "torch, stable_baselines3, scipy"),
    (["tune", "puck-rm", "--algo", "DQN", "--trials", "1"], "crm tune",
     "torch, stable_baselines3, scipy, optuna"),
])
def test_a_deep_command_on_the_light_install_says_which_extra_in_one_line(argv, command,
                                                                          missing):
    proc = _run_without(LIGHT, f"""
        from crm.experiments.cli import main

        print("status", main({argv!r}))
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split() == ["status", "1"], proc.stdout
    assert proc.stderr == (f'{command} needs {missing}, which are not installed: pip install '
                           f'"crm-rl[experiments]" (or, in a checkout, pip install -e '
                           f'".[experiments]")\n'), proc.stderr  # one line, no traceback
