"""Packaging promises: the simulator, the protocol, the Gymnasium env and the non-learning
managers install and run without torch (it is only in the ``manager`` extra), and asking for
a torch manager without torch is one clear line. A child interpreter gets a meta-path finder
that answers every ``import torch`` (and its submodules) as an uninstalled package would:
ModuleNotFoundError, with nothing put in ``sys.modules`` (libraries such as scipy look there)."""

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

NO_TORCH = """\
import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _NoTorch())
"""


def run_without_torch(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", NO_TORCH + textwrap.dedent(code)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_blocker_really_hides_torch(tmp_path):
    r = run_without_torch("import torch\n", tmp_path)
    assert r.returncode != 0 and ("ModuleNotFoundError" in r.stderr or "ImportError" in r.stderr)


def test_simulator_protocol_gym_env_and_simple_managers_run_without_torch(tmp_path):
    r = run_without_torch(
        """
        import protocol, gym_env, sim_server.cli, manager_agent.cli, experiments.hybrid_run
        from sim_server.cli import main
        assert main(["--team", "night1_none", "--solo", "human", "--tasks", "left",
                     "--seeds", "0:2", "--results", "solo.jsonl"]) == 0
        from manager_agent.managers import load_manager
        assert load_manager("random", seed=1) is not None
        assert load_manager("always-ai") is not None
        import gymnasium
        env = gymnasium.make(gym_env.INPROCESS_ID, team="night1_none")
        obs, info = env.reset()
        obs, *_ = env.step(0)
        assert env.observation_space.contains(obs)
        assert not any(m == "torch" or m.startswith("torch.") for m in sys.modules)
        import experiments.stats  # scipy: its array-API layer must not need torch either
        assert experiments.stats.wilson(3, 10)[0] > 0
        print("ran")
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ran" in r.stdout
    assert len((tmp_path / "solo.jsonl").read_text().splitlines()) == 3  # header + 2 episodes


def test_the_sac_manager_without_torch_is_one_clear_line(tmp_path):
    r = run_without_torch(
        """
        from manager_agent.managers import load_manager
        try:
            load_manager("sac")
        except ValueError as exc:
            print(exc)
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "needs torch" in r.stdout and "[manager]" in r.stdout
    assert len(r.stdout.strip().splitlines()) == 1


def test_license_and_citation_agree_with_the_package_metadata():
    import tomllib

    import yaml

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert (ROOT / "LICENSE").read_text().startswith(f"{project['license']['text']} License")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["version"] == project["version"]
    assert cff["license"] == project["license"]["text"]
    assert cff["preferred-citation"]["doi"] == "10.1145/3687130"  # the paper it reproduces


def test_torch_is_only_in_the_manager_extra():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert not any(d.startswith("torch") for d in project["dependencies"])
    assert any(d.startswith("torch") for d in project["optional-dependencies"]["manager"])
