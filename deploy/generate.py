"""Write a deployment's router config, credentials and client configs for any number of simulators.

    python deploy/generate.py --sims 16 --out my-deploy            # random passwords
    python deploy/generate.py --sims 4 --demo --out deploy         # the files checked in here
    python deploy/generate.py --sims 16 --tls --out my-deploy      # TLS endpoints, its own CA

It writes ``router.json5`` (user/password authentication and the access-control list),
``credentials.txt`` (the router's ``user:password`` dictionary) and ``clients/<identity>.json5``
for the identities ``manager``, ``sim-0`` .. ``sim-<N-1>`` and ``observer``. The ACL is the one
``deploy/README.md`` describes: each simulator identity may speak only for its own sim id, only
the manager may publish delegations, the observer only listens. The checked-in files of this
folder are this script's output for ``--sims 4 --demo`` (a test keeps them so), so a rule is
written once, here.

``--tls``: the router listens on ``tls/0.0.0.0:7447`` only, and every client connects to
``tls/router:7447`` trusting only this deployment's CA. The script makes that CA and the
router's certificate with the ``openssl`` command (``tls/ca.pem``, ``tls/router.pem`` and their
keys; ``--tls-names`` are the names and addresses the certificate is valid for). Passwords
then travel encrypted, and a client that does not trust the CA, or speaks plain TCP, is refused.
Relative paths in these files resolve from the file's folder (``protocol.transport.load_config_file``).

Passwords: ``--demo`` writes the guessable ``<identity>-demo-secret`` (for the examples and
tests); otherwise each is 24 random URL-safe characters from :mod:`secrets` (unpredictable on
purpose, so not seeded). An existing output folder's files are replaced only with
``--force``; every file is written to a temporary name first and renamed, so a failure leaves
no half-written config.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: What every authenticated client may receive, and the declarations it may make to hear
#: others (with default deny these must be allowed, or traffic vanishes silently).
HEARS = [
    "put", "delete", "declare_subscriber", "declare_queryable", "query", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
]  # fmt: skip
LISTENS = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
MANAGER_SPEAKS = ["**/sim/*/delegation", "**/manager/*/error", "**/alive/manager/*"]
MANAGER_ASKS = ["**/sim/*/hello", "**/sim/*/stats"]
SIM_MESSAGES = ["put", "declare_queryable", "reply", "liveliness_token"]
#: The keys a simulator identity may speak on, for its own id only (``{id}``).
SIM_KEYS = [
    "**/sim/{id}/event", "**/sim/{id}/hello", "**/sim/{id}/error",
    "**/sim/{id}/stats", "**/alive/sim/{id}", "**/alive/sim/{id}/instance/*",
]  # fmt: skip
MAX_SIMS = 10_000
_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")

ROUTER_HEAD = """\
// The Zenoh router of a hybrid-delegation deployment: user/password authentication and an
// access-control list under which
//   * only the `manager` identity may publish delegations (`**/sim/*/delegation`): delegations
//     travel as PUTs, so that is the path the rules cover;
//   * each simulator identity ({sims}) may publish events and its hello, answer hello
//     and stats queries and hold liveliness tokens *for its own sim id only*, so that a
//     credentialed simulator can disturb only its own episodes;
//   * an `observer` may listen to everything and publish nothing.
// Default deny: every message kind not allowed below is dropped, including the declarations
// (subscribers, queryables, liveliness) that must flow from the router back to the clients:
// hence the "egress" rules.
//
// Written by `python deploy/generate.py --sims {n}{demo}`: change the rules there, not here.
// The same file serves `zenohd -c router.json5` (the eclipse/zenoh:1.10.2 image) and
// `python deploy/router.py --config router.json5` (the stand-in used by the tests).
// The dictionary file path is relative: zenohd resolves it from its working directory
// (docker-compose sets it to /deploy); deploy/router.py resolves it from this file's folder.
"""

CLIENT = """\
// Client config of the `{user}` identity: connects to the router only, authenticates as {user}.
// Change the password here and in ../credentials.txt together{demo}.
{{
  mode: "client",
  connect: {{ endpoints: ["{proto}/router:7447"] }},
  scouting: {{ multicast: {{ enabled: false }} }},
  transport: {{
    shared_memory: {{ enabled: false }},
    auth: {{ usrpwd: {{ user: {user_json}, password: {password_json} }} }},{tls}
  }},
}}
"""
CLIENT_TLS = """
    link: {{ tls: {{ root_ca_certificate: "../tls/ca.pem" }} }},"""
ROUTER_TLS = """
    link: {{
      tx: {{ lease: 2000 }},
      tls: {{ listen_private_key: "tls/router.key", listen_certificate: "tls/router.pem" }},
    }},"""


def sim_ids(n: int) -> list[str]:
    return [f"sim-{i}" for i in range(n)]


def identities(n: int) -> list[str]:
    return ["manager", *sim_ids(n), "observer"]


def _list(items: list[str], indent: str, width: int = 98) -> str:
    """A JSON5 list of strings: on one line when it fits, else filled to ``width``."""
    quoted = [json.dumps(x) for x in items]
    one = "[" + ", ".join(quoted) + "]"
    if len(indent) + 20 + len(one) <= width:
        return one
    lines, line = [], ""
    for q in quoted:
        if line and len(indent) + 2 + len(line) + len(q) + 2 > width:
            lines.append(line)
            line = ""
        line += q + ", "
    lines.append(line)
    return "[\n" + "".join(f"{indent}  {x.rstrip()}\n" for x in lines) + f"{indent}]"


def _rule(rid: str, flows: str, messages: list[str], keys: list[str], note: str = "") -> str:
    ind = "        "
    head = f"{ind}// {note}\n" if note else ""
    return (
        "      {\n"
        + head
        + f'{ind}id: {json.dumps(rid)},\n{ind}permission: "allow",\n'
        + f"{ind}flows: [{json.dumps(flows)}],\n"
        + f"{ind}messages: {_list(messages, ind)},\n"
        + f"{ind}key_exprs: {_list(keys, ind)},\n"
        + "      },\n"
    )


def router_json5(n: int, demo: bool, tls: bool = False) -> str:
    """The router config for ``n`` simulator identities."""
    sims = sim_ids(n)
    rules = _rule(
        "everyone-hears",
        "egress",
        HEARS,
        ["**"],
        "What every authenticated client may receive from the router, and the declarations\n"
        "        // it may make to hear others: without these, traffic vanishes silently.",
    )
    rules += _rule("everyone-listens", "ingress", LISTENS, ["**"])
    rules += _rule("manager-speaks", "ingress", ["put", "liveliness_token"], MANAGER_SPEAKS)
    rules += _rule("manager-asks", "ingress", ["query"], MANAGER_ASKS)
    for sid in sims:
        rules += _rule(
            f"{sid}-speaks",
            "ingress",
            SIM_MESSAGES,
            [k.format(id=sid) for k in SIM_KEYS],
            f"{sid} speaks for itself only: its own events, hello, errors, stats and tokens.",
        )
    subjects = "".join(
        f"      {{ id: {json.dumps(i)}, usernames: [{json.dumps(i)}] }},\n" for i in identities(n)
    )
    policies = (
        "      {\n"
        '        rules: ["everyone-hears", "everyone-listens"],\n'
        f"        subjects: {_list(identities(n), '        ')},\n"
        "      },\n"
        '      { rules: ["manager-speaks", "manager-asks"], subjects: ["manager"] },\n'
        + "".join(
            f"      {{ rules: [{json.dumps(s + '-speaks')}], subjects: [{json.dumps(s)}] }},\n"
            for s in sims
        )
    )
    span = f"{sims[0]} .. {sims[-1]}" if n > 1 else sims[0]
    return (
        ROUTER_HEAD.format(
            sims=span, n=n, demo=(" --demo" if demo else "") + (" --tls" if tls else "")
        )
        + "{\n"
        + '  mode: "router",\n'
        + f'  listen: {{ endpoints: ["{"tls" if tls else "tcp"}/0.0.0.0:7447"] }},\n'
        + "  scouting: { multicast: { enabled: false }, gossip: { enabled: true } },\n"
        + "  transport: {\n"
        + "    shared_memory: { enabled: false },"
        + (ROUTER_TLS.format() if tls else "\n    link: { tx: { lease: 2000 } },")
        + "\n"
        + '    auth: { usrpwd: { dictionary_file: "credentials.txt" } },\n'
        + "  },\n"
        + "  access_control: {\n"
        + "    enabled: true,\n"
        + '    default_permission: "deny",\n'
        + "    rules: [\n"
        + rules
        + "    ],\n"
        + "    subjects: [\n"
        + subjects
        + "    ],\n"
        + "    policies: [\n"
        + policies
        + "    ],\n"
        + "  },\n"
        + "}\n"
    )


def passwords(n: int, demo: bool) -> dict[str, str]:
    if demo:
        return {i: f"{i}-demo-secret" for i in identities(n)}
    return {i: secrets.token_urlsafe(18) for i in identities(n)}


def files(n: int, demo: bool, tls: bool = False) -> dict[str, str]:
    """Every text file of the deployment, by relative path (the TLS keys: :func:`tls_files`)."""
    if not 1 <= n <= MAX_SIMS:
        raise ValueError(f"--sims must be 1..{MAX_SIMS}, got {n}")
    pw = passwords(n, demo)
    out = {"router.json5": router_json5(n, demo, tls)}
    out["credentials.txt"] = "".join(f"{user}:{p}\n" for user, p in pw.items())
    for user, p in pw.items():
        out[f"clients/{user}.json5"] = CLIENT.format(
            user=user,
            user_json=json.dumps(user),
            password_json=json.dumps(p),
            demo=" (demo credentials)" if demo else "",
            proto="tls" if tls else "tcp",
            tls=CLIENT_TLS.format() if tls else "",
        )
    return out


def tls_files(names: list[str]) -> dict[str, bytes]:
    """A new CA and the router's certificate for ``names`` (DNS names or IP addresses), made by
    the ``openssl`` command: ``tls/ca.pem``, ``tls/ca.key``, ``tls/router.pem``, ``tls/router.key``.
    Keep ``ca.key`` offline: it signs for the deployment."""
    if shutil.which("openssl") is None:
        raise ValueError("--tls needs the openssl command, which is not on PATH")
    bad = [x for x in names if not _HOST.fullmatch(x)]
    if not names or bad:
        raise ValueError(f"--tls-names: not a host name or address: {bad or names}")
    san = ",".join(f"IP:{x}" if _is_ip(x) else f"DNS:{x}" for x in names)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "ext.cnf").write_text(
            f"subjectAltName={san}\nbasicConstraints=CA:FALSE\n"
            "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n"
        )
        ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
        for argv in (
            ["req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "3650",
             "-subj", "/CN=hybrid-delegation deployment CA"],
            ["req", *ec, "-keyout", "router.key", "-out", "router.csr", "-subj", "/CN=router"],
            ["x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
             "-CAcreateserial", "-out", "router.pem", "-days", "825", "-extfile", "ext.cnf"],
        ):  # fmt: skip
            r = subprocess.run(["openssl", *argv], cwd=d, capture_output=True, text=True)
            if r.returncode != 0:
                last = (r.stderr.strip().splitlines() or ["failed"])[-1]
                raise ValueError(f"openssl {argv[0]}: {last}")
        return {
            f"tls/{n}": (d / n).read_bytes()
            for n in ("ca.pem", "ca.key", "router.pem", "router.key")
        }


_HOST = re.compile(r"[A-Za-z0-9.:-]{1,253}")


def _is_ip(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def write(out: Path, content: dict[str, str | bytes], force: bool) -> None:
    """Write every file (temporary name, then rename); refuse to replace without ``force``.
    Secrets (passwords, keys) are readable by their owner only."""
    clash = [rel for rel in content if (out / rel).exists()]
    if clash and not force:
        raise ValueError(f"{out / clash[0]} exists (and {len(clash) - 1} more); --force replaces")
    for rel, data in content.items():
        path = out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_bytes(data if isinstance(data, bytes) else data.encode())
        if rel == "credentials.txt" or rel.startswith("clients/") or rel.endswith(".key"):
            os.chmod(tmp, 0o600)
        os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="generate",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--sims", type=int, required=True, help="number of simulator identities")
    ap.add_argument("--out", required=True, help="folder to write into (created if missing)")
    ap.add_argument("--demo", action="store_true", help="guessable demo passwords")
    ap.add_argument("--force", action="store_true", help="replace existing files")
    ap.add_argument("--tls", action="store_true", help="TLS endpoints with a new CA (openssl)")
    ap.add_argument(
        "--tls-names",
        default="router,localhost,127.0.0.1",
        help="comma list: the names and addresses the router's certificate is valid for",
    )
    args = ap.parse_args(argv)
    try:
        content: dict[str, str | bytes] = dict(files(args.sims, args.demo, args.tls))
        if args.tls:
            content.update(tls_files([x.strip() for x in args.tls_names.split(",") if x.strip()]))
        write(Path(args.out), content, args.force)
    except ValueError as exc:
        print(f"generate: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"generate: {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    extra = ", tls/ (CA and router certificate)" if args.tls else ""
    print(
        f"generate: wrote router.json5, credentials.txt, {args.sims + 2} clients{extra} to {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
