"""docker-compose.yml, checked without a Docker engine.

The file is parsed; every program service's command is parsed by the real CLI parsers of
``sim-server`` and ``manager-agent``; image tags, client mode, identities, environment,
volumes and health checks are checked against the files they name; then the same topology is
run as local processes: each service's own command, with the container paths mapped to local
ones and the router replaced by deploy/router.py on the same config.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import sys
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh

from experiments.topology import DEPLOY, ROOT, manager_summary, parse_stats
from manager_agent import cli as manager_cli
from sim_server import cli as sim_cli

COMPOSE = ROOT / "docker-compose.yml"
ROUTER = "tcp/router:7447"
_VARIABLE = re.compile(r"\$\{(\w+):-([^}]*)\}")


def interpolate(node: Any, env: dict[str, str]) -> Any:
    """Compose's ``${NAME:-default}`` substitution, over the whole parsed file."""
    if isinstance(node, str):
        return _VARIABLE.sub(lambda m: env.get(m[1], m[2]), node)
    if isinstance(node, list):
        return [interpolate(x, env) for x in node]
    if isinstance(node, dict):
        return {k: interpolate(v, env) for k, v in node.items()}
    return node


def services(env: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
    return interpolate(yaml.safe_load(COMPOSE.read_text())["services"], env or {})


def program_services(env: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
    return {name: s for name, s in services(env).items() if name != "router"}


def mounts(service: dict[str, Any]) -> dict[str, Path]:
    """Container path -> local path of a service's bind mounts."""
    out = {}
    for spec in service.get("volumes", []):
        local, container = spec.split(":")[:2]
        out[container] = (ROOT / local).resolve()
    return out


def local_path(service: dict[str, Any], path: str) -> Path:
    """Where a container path of ``service`` lives on this machine (it must be mounted)."""
    for container, local in mounts(service).items():
        if path == container or path.startswith(container + "/"):
            return local / path[len(container) :].lstrip("/")
    raise AssertionError(f"{path} is on no volume of the service")


def parse(service: dict[str, Any]) -> tuple[str, Any]:
    """(program, argparse namespace) of a service's command, by the program's own parser."""
    program, *argv = service["command"]
    if program == "sim-server":
        return program, sim_cli.run_parser().parse_args(argv)
    if program == "manager-agent":
        return program, manager_cli.parse_args(argv)
    raise AssertionError(f"unknown program {program!r}")


def zenoh_user(config: Path) -> str:
    cfg = zenoh.Config.from_file(str(config))
    return json.loads(cfg.get_json("transport/auth/usrpwd/user"))


def test_router_image_is_pinned_to_the_python_package() -> None:
    router = services()["router"]
    assert router["image"] == f"eclipse/zenoh:{metadata.version('eclipse-zenoh')}"
    assert router["command"][:2] == ["-c", "/deploy/router.json5"]
    assert local_path(router, "/deploy/router.json5") == DEPLOY / "router.json5"
    # zenohd resolves the relative dictionary file from its working directory.
    cfg = zenoh.Config.from_file(str(DEPLOY / "router.json5"))
    dictionary = json.loads(cfg.get_json("transport/auth/usrpwd/dictionary_file"))
    assert (local_path(router, router["working_dir"]) / dictionary).is_file()
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"]
    assert router["ports"] == ["7447:7447"]
    assert "healthcheck" in router


@pytest.mark.parametrize("name", sorted(program_services()))
def test_program_service_command_and_environment(name: str) -> None:
    service = program_services()[name]
    program, args = parse(service)  # an unknown flag or a bad value exits here
    assert service["image"].startswith("hybrid-delegation:") and service["build"] == "."
    assert service["environment"]["PYTHONUNBUFFERED"] == "1"
    assert args.mode == "client" and args.connect == [ROUTER] and args.listen == []
    config = local_path(service, args.zenoh_config)
    assert config.is_file()
    own_id = args.sim_id if program == "sim-server" else args.manager_id
    assert zenoh_user(config) == own_id or (
        program == "manager-agent" and zenoh_user(config) == "manager"
    )
    credentials = (DEPLOY / "credentials.txt").read_text().split()
    assert any(line.startswith(zenoh_user(config) + ":") for line in credentials)
    health = service["healthcheck"]["test"]
    assert health[:3] == ["CMD", "python", "/deploy/healthcheck.py"]
    assert local_path(service, health[2]).is_file()
    assert f"{'sim' if program == 'sim-server' else 'manager'}/{own_id}" in health
    if program == "sim-server":
        assert local_path(service, args.results).parent == ROOT / "results"
        manager = program_services()["manager"]
        assert args.accept_from == parse(manager)[1].manager_id
        assert args.prefix == parse(manager)[1].prefix
        assert service["depends_on"]["manager"]["condition"] == "service_healthy"
    else:
        assert args.manager == "sac"
        sac = tomllib.loads(local_path(service, args.manager_config).read_text())
        checkpoint = local_path(service, sac["save_path"])
        assert checkpoint.parent == ROOT / "checkpoints"
        assert service["stop_signal"] == "SIGINT"  # the checkpoint is saved on a clean exit


def test_the_image_has_the_mount_points_and_the_pinned_torch() -> None:
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "torch==2.13.0" in dockerfile and "download.pytorch.org/whl/cpu" in dockerfile
    assert "RUN mkdir -p /results /checkpoints /deploy" in dockerfile
    for service in program_services().values():
        assert {"/deploy", "/results"} <= set(mounts(service))


def test_sim_ids_and_seeds_do_not_overlap() -> None:
    sims = [parse(s)[1] for s in program_services().values() if s["command"][0] == "sim-server"]
    assert len(sims) >= 2
    assert len({a.sim_id for a in sims}) == len(sims)
    seeds = [set(a.seeds) for a in sims]
    assert sum(map(len, seeds)) == len(set().union(*seeds))


def local_command(service: dict[str, Any], stack, tmp: Path, router: str = ROUTER) -> list[str]:
    """A service's command for this machine: container paths mapped, the router replaced."""
    program, *argv = service["command"]
    out = [str(Path(sys.executable).with_name(program))]
    for arg in argv:
        if arg == router:
            arg = stack.endpoint()
        elif arg == "hdt":
            arg = stack.prefix
        elif arg.startswith("/results/"):
            arg = str(tmp / Path(arg).name)
        elif arg == "/deploy/sac.toml":
            toml = tmp / "sac.toml"
            toml.write_text(
                f'save_path = "{tmp / "sac.pt"}"\nlog_path = "{tmp / "sac.log.jsonl"}"\n'
            )
            arg = str(toml)
        elif arg.startswith("/deploy/"):
            arg = str(local_path(service, arg))
        out.append(arg)
    if program == "sim-server":  # fewer episodes than the deployment
        out[out.index("--seeds") + 1] = "0:1"
        out += ["--tasks", "left,right"]
    return out


@pytest.fixture(scope="module")
def tls_deploy(tmp_path_factory) -> Path:
    """The TLS deployment the compose file's header tells how to make."""
    if shutil.which("openssl") is None:
        pytest.skip("needs openssl")
    spec = importlib.util.spec_from_file_location("deploy_generate", DEPLOY / "generate.py")
    generate = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generate)
    out = tmp_path_factory.mktemp("deploy-tls")
    assert generate.main(["--sims", "2", "--tls", "--out", str(out)]) == 0
    shutil.copy(DEPLOY / "sac.toml", out)
    shutil.copy(DEPLOY / "healthcheck.py", out)
    return out


def test_the_tls_variables_switch_every_program_and_mount(tls_deploy) -> None:
    env = {"HYBRID_DEPLOY": str(tls_deploy), "HYBRID_ROUTER": "tls/router:7447"}
    for name, service in services(env).items():
        assert mounts(service)["/deploy"] == tls_deploy, name
        if name != "router":
            assert parse(service)[1].connect == ["tls/router:7447"], name
    cfg = zenoh.Config.from_file(str(tls_deploy / "router.json5"))
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tls/0.0.0.0:7447"]


@pytest.mark.parametrize("transport", ["tcp", "tls"])
def test_the_compose_topology_runs_as_local_processes(stacks, transport, request) -> None:
    if transport == "tls":
        deploy = request.getfixturevalue("tls_deploy")
        router = "tls/router:7447"
        env = {"HYBRID_DEPLOY": str(deploy), "HYBRID_ROUTER": router}
    else:
        deploy, router, env = DEPLOY, ROUTER, {}
    stack = stacks(acl=True, deploy=deploy, proto=transport)
    stack.router()
    tmp = stack.log_dir
    svc = program_services(env)
    mgr = stack.start("manager", local_command(svc["manager"], stack, tmp, router))
    mgr.wait_text(" serving ", 60.0)
    health = svc["manager"]["healthcheck"]["test"][1:]
    health = [sys.executable] + [
        str(local_path(svc["manager"], a)) if a.startswith("/deploy/") else a for a in health[1:]
    ]
    health[health.index("hdt")] = stack.prefix
    check = stack.start("health", [*health, "--connect", stack.endpoint()])
    assert check.popen.wait(30) == 0, check.err()
    sims = [
        stack.start(n, local_command(s, stack, tmp, router))
        for n, s in svc.items()
        if n != "manager"
    ]
    for sim in sims:
        assert sim.popen.wait(90) == 0, sim.err()[-2000:]
    assert mgr.stop(60) == 0
    summary = manager_summary(mgr.err())
    stats = [parse_stats(s.err(), "SimulatorStats") for s in sims]
    accepted = sum(st["accepted"] for st in stats)
    # Every seed completes; an attempt aborted by a slow first decision is rerun, and then
    # dropped from learning on the manager's side: the two sides still agree.
    assert summary["ended"] - summary["dropped"] == 2 * len(sims)
    # (a reply that arrived after its request timed out is counted "late", not accepted)
    assert summary["link"]["replies"] == accepted + sum(st["late"] for st in stats) > 0
    for name in svc:
        if name != "manager":
            lines = [json.loads(x) for x in (tmp / f"{name}.jsonl").read_text().splitlines()]
            done = [r for r in lines if r["type"] == "episode" and r["outcome"] != "aborted"]
            assert [(r["seed"], r["task"]) for r in done] == [(0, "left"), (0, "right")]
    assert (tmp / "sac.pt").is_file(), "the SAC manager saved its checkpoint on SIGINT"
