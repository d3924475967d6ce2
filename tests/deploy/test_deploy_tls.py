"""TLS on real processes: a deployment written by ``deploy/generate.py --tls`` (its own CA, the
router listening on TLS only). The real router, manager and simulator run a managed episode set
over it; a plain-TCP client, a client that trusts no CA and one that trusts another
deployment's CA are all refused."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest
import zenoh

from experiments.topology import DEPLOY, client_config
from protocol.transport import load_config_file

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")

_spec = importlib.util.spec_from_file_location("deploy_generate", DEPLOY / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)


@pytest.fixture(scope="module")
def tls_deploy(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tls")
    assert generate.main(["--sims", "2", "--tls", "--out", str(out)]) == 0
    return out


def open_client(config: Path, endpoint: str, ca: str | None = "keep") -> zenoh.Session:
    cfg = load_config_file(config)
    if ca is None:
        cfg.insert_json5("transport/link/tls/root_ca_certificate", "null")
    elif ca != "keep":
        cfg.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(ca))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return zenoh.open(cfg)


def test_managed_episodes_run_over_tls(stacks, tls_deploy, tmp_path) -> None:
    stack = stacks(deploy=tls_deploy, proto="tls")
    stack.router()
    stack.manager("random")
    results = tmp_path / "sim-0.jsonl"
    sim = stack.sim("sim-0", seeds="0:3", tasks="left", results=results)
    assert sim.popen.wait(90) == 0, sim.err()
    episodes = [json.loads(x) for x in results.read_text().splitlines()[1:]]
    assert len(episodes) == 3 and all(e["outcome"] != "aborted" for e in episodes)
    assert all(e["decisions"] for e in episodes)  # managed: the manager answered over TLS


def test_plain_tcp_and_untrusted_clients_are_refused(stacks, tls_deploy, tmp_path) -> None:
    stack = stacks(deploy=tls_deploy, proto="tls")
    stack.router()
    mine = client_config("observer", tls_deploy)
    open_client(mine, stack.endpoint()).close()  # the control: trusted TLS connects
    with pytest.raises(zenoh.ZError):
        open_client(mine, f"tcp/127.0.0.1:{stack.port}")  # plain TCP on the TLS port
    with pytest.raises(zenoh.ZError):
        open_client(mine, stack.endpoint(), ca=None)  # trusts no deployment CA
    other = tmp_path / "other"
    assert generate.main(["--sims", "1", "--tls", "--out", str(other)]) == 0
    with pytest.raises(zenoh.ZError):
        open_client(mine, stack.endpoint(), ca=str(other / "tls" / "ca.pem"))


def test_tls_files_are_private_and_a_missing_one_is_named(tls_deploy, tmp_path) -> None:
    for key in ("ca.key", "router.key"):
        assert (tls_deploy / "tls" / key).stat().st_mode & 0o077 == 0
    copy = tmp_path / "copy"
    shutil.copytree(tls_deploy, copy)
    (copy / "tls" / "ca.pem").unlink()
    with pytest.raises(ValueError, match=r"root_ca_certificate \.\./tls/ca\.pem: no such file"):
        load_config_file(copy / "clients" / "sim-0.json5")
