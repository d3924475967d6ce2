"""How a process joins the Zenoh network: one frozen config, one ``open_session``.

The defaults encode what was measured on Zenoh 1.10 (see README.md, "Transport"):

* peer mode, listening on loopback only (``tcp/127.0.0.1:0``) unless told otherwise, so a
  default process never exposes a port on other interfaces;
* multicast scouting off: processes meet only through explicit ``listen``/``connect``
  endpoints, so two experiments on one host never cross-talk;
* shared memory off (it brings nothing for sub-KiB messages and leaves files in /dev/shm);
* a 2 s link lease, so a *hung* peer is declared dead (liveliness DELETE) in about 2 s
  instead of the default 10 s; a killed peer is seen at once in any case;
* a short connect retry (250 ms doubling to 1 s): in peer mode ``open`` does not fail when a
  ``connect`` endpoint is not listening yet, it returns and keeps retrying in the background,
  so a simulator may start before its manager and simply wait for the manager's liveliness.
  In client mode Zenoh's own default stands: ``open`` fails at once when no endpoint answers.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import re
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import zenoh

from protocol.auth import Signer

MODES: Final = ("peer", "client", "router")
#: Where a peer listens when no ``listen`` endpoint is given: loopback, a free port.
DEFAULT_LISTEN: Final = ("tcp/127.0.0.1:0",)


@dataclass(frozen=True, slots=True)
class TransportConfig:
    """Everything the protocol needs to know about the Zenoh session it runs on.

    ``config_file`` (a Zenoh JSON5 file) is loaded first and everything below is written over
    it, except ``mode`` when None and ``listen``/``connect`` when empty: use it for what this
    class does not express (TLS, user/password, access control).
    """

    mode: str | None = None
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    multicast_scouting: bool = False
    shared_memory: bool = False
    #: ``transport/link/tx/lease``: how long a silent peer lives on (liveliness, links).
    lease_ms: int = 2000
    #: ``transport/link/rx/max_message_size``: Zenoh drops a larger message before it is
    #: reassembled (its default is 1 GiB: one hostile put could cost that much memory). Four
    #: times the protocol's payload limit (``MAX_PAYLOAD_BYTES``, 256 KiB).
    max_message_bytes: int = 1024 * 1024
    #: ``transport/link/tx/queue/size/data``: how many batches of the data priority (the
    #: protocol's messages) may wait for Zenoh's sending thread. Zenoh's default, 2, makes a
    #: ``put`` block as soon as two express messages wait for that thread, which on busy cores
    #: happens at every few events (README.md, "Transport"); 16 is Zenoh's maximum.
    tx_batches: int = 16
    #: A file holding the fabric's shared secret (``protocol/auth.py``): the links sign what
    #: they send and reject what is not signed. None: no authentication (version 1's default).
    auth_key_file: str | None = None
    #: ``connect/retry``: first and longest wait between attempts to reach a ``connect``
    #: endpoint that does not answer (peer and router modes).
    connect_retry_ms: tuple[int, int] = (250, 1000)

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)} or None, got {self.mode!r}")
        for name in ("listen", "connect"):
            value = getattr(self, name)
            if isinstance(value, str) or not all(isinstance(e, str) and e for e in value):
                raise ValueError(f"{name} must be a sequence of endpoint strings, got {value!r}")
            object.__setattr__(self, name, tuple(value))
        if self.lease_ms < 500:
            raise ValueError(f"lease_ms must be >= 500, got {self.lease_ms}")
        first, longest = self.connect_retry_ms
        if not 0 < first <= longest:
            raise ValueError(
                f"connect_retry_ms must be 0 < first <= longest, got {(first, longest)}"
            )

    @property
    def effective_mode(self) -> str:
        return self.mode or "peer"

    def to_zenoh_config(self) -> zenoh.Config:
        """The ``zenoh.Config`` this describes (every key checked to exist in Zenoh 1.10)."""
        if self.config_file and not Path(self.config_file).is_file():  # Zenoh's own is unclear
            raise ValueError(f"--zenoh-config {self.config_file}: no such file")
        cfg = load_config_file(self.config_file) if self.config_file else zenoh.Config()
        if self.mode is not None or not self.config_file:
            cfg.insert_json5("mode", json.dumps(self.effective_mode))
        listen = self.listen
        if not listen and not self.config_file and self.effective_mode == "peer":
            listen = DEFAULT_LISTEN
        if listen:
            cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if self.connect:
            cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        first, longest = self.connect_retry_ms
        cfg.insert_json5(
            "connect/retry",
            json.dumps(
                {"period_init_ms": first, "period_max_ms": longest, "period_increase_factor": 2}
            ),
        )
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        cfg.insert_json5("transport/shared_memory/enabled", json.dumps(self.shared_memory))
        cfg.insert_json5("transport/link/tx/lease", str(int(self.lease_ms)))
        cfg.insert_json5("transport/link/rx/max_message_size", str(int(self.max_message_bytes)))
        cfg.insert_json5("transport/link/tx/queue/size/data", str(int(self.tx_batches)))
        return cfg

    def signer(self) -> Signer | None:
        """The signer of ``auth_key_file`` (None without one); a bad file is a ValueError."""
        return None if self.auth_key_file is None else Signer.from_file(self.auth_key_file)

    # --- command line --------------------------------------------------------------------------
    @staticmethod
    def add_arguments(parser: argparse.ArgumentParser) -> None:
        """Add ``--mode --listen --connect --zenoh-config --multicast-scouting --lease-ms
        --auth-key-file``."""
        group = parser.add_argument_group("Zenoh transport")
        group.add_argument("--mode", choices=MODES, default=None, help="Zenoh mode (peer)")
        group.add_argument(
            "--listen",
            action="append",
            default=[],
            metavar="ENDPOINT",
            help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; "
            "default for a peer: tcp/127.0.0.1:0)",
        )
        group.add_argument(
            "--connect",
            action="append",
            default=[],
            metavar="ENDPOINT",
            help="endpoint to connect to (repeatable); a peer retries until it answers",
        )
        group.add_argument(
            "--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 config file"
        )
        group.add_argument(
            "--multicast-scouting",
            action="store_true",
            help="let Zenoh discover peers by multicast (off by default)",
        )
        group.add_argument(
            "--lease-ms", type=int, default=2000, help="link lease: a hung peer is dropped after it"
        )
        group.add_argument(
            "--auth-key-file",
            default=None,
            metavar="FILE",
            help="the fabric's shared secret (>= 16 bytes): sign every message, reject unsigned "
            "ones (protocol/README.md, Security)",
        )

    @classmethod
    def from_namespace(cls, ns: argparse.Namespace) -> TransportConfig:
        return cls(
            mode=ns.mode,
            listen=tuple(ns.listen),
            connect=tuple(ns.connect),
            config_file=ns.zenoh_config,
            multicast_scouting=bool(ns.multicast_scouting),
            lease_ms=int(ns.lease_ms),
            auth_key_file=getattr(ns, "auth_key_file", None),
        )

    @classmethod
    def from_args(cls, argv: Sequence[str]) -> TransportConfig:
        """Read only the transport flags of ``argv`` (other flags are left alone)."""
        parser = argparse.ArgumentParser(add_help=False)
        cls.add_arguments(parser)
        ns, _ = parser.parse_known_args(list(argv))
        return cls.from_namespace(ns)


#: The file paths a Zenoh config may hold (credentials, TLS keys and certificates).
CONFIG_FILE_KEYS: Final = (
    "transport/auth/usrpwd/dictionary_file",
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/connect_certificate",
)


def load_config_file(path: str | Path) -> zenoh.Config:
    """A Zenoh JSON5 config file with its relative file paths resolved from the file's folder
    (Zenoh resolves them from the working directory), so that a deployment folder works from
    anywhere; a named file that is missing is a ValueError naming it (Zenoh's own error is a
    TLS handshake failure much later)."""
    cfg = zenoh.Config.from_file(str(path))
    for key in CONFIG_FILE_KEYS:
        raw = cfg.get_json(key)
        value = json.loads(raw) if raw else None
        if not isinstance(value, str):
            continue
        resolved = Path(value) if Path(value).is_absolute() else Path(path).resolve().parent / value
        if not resolved.is_file():
            raise ValueError(f"{path}: {key.rsplit('/', 1)[1]} {value}: no such file")
        cfg.insert_json5(key, json.dumps(resolved.as_posix()))
    return cfg


def zenoh_error_text(exc: BaseException) -> str:
    """Zenoh's error message on one line, without the Rust source location it appends
    (``... at /root/.cargo/.../orchestrator.rs:447.``): the cause, for a one-line report."""
    text = " ".join(str(exc).split())
    return re.sub(r"\s+at /\S+\.rs:\d+\.?", "", text).strip() or type(exc).__name__


_log_initialised = False


def open_session(cfg: TransportConfig | None = None) -> zenoh.Session:
    """Open a Zenoh session for ``cfg`` (default: a loopback peer).

    Always close it (``with open_session(...) as s:`` or ``s.close()``): a session with a
    callback subscriber left open keeps the process alive at exit. Never fork a process that
    holds an open session; start other processes with ``spawn``/``subprocess``.
    Raises ``zenoh.ZError`` when Zenoh refuses (bad endpoint, client mode with nothing to
    connect to, port in use).
    """
    global _log_initialised
    if not _log_initialised:
        # Honour RUST_LOG once per process, the only way to see Zenoh's own diagnostics.
        zenoh.try_init_log_from_env()
        _log_initialised = True
    return zenoh.open((cfg or TransportConfig()).to_zenoh_config())


#: A listen endpoint with port 0 (Zenoh would pick a free port and never say which).
_ANY_PORT = re.compile(
    r"(?P<proto>tcp|tls|ws|udp|quic)/(?P<host>\[[^\]]*\]|[^/\[\]:]+):0(?P<rest>[?#].*)?"
)
_DATAGRAM = ("udp", "quic")


def free_port(host: str = "127.0.0.1", proto: str = "tcp") -> int | None:
    """A port free on ``host`` now (the OS's choice), or None when ``host`` cannot be bound.

    The port is bound later, often by another process (a child told ``--listen``), and in
    between any process asking the OS for a free port (a second pytest-xdist worker, a suite's
    cells side by side) could be handed the same one. So a TCP port is held: a connection to
    itself, closed from the listening side first, leaves the port in TIME_WAIT, which the
    kernel's own choices (a bind to port 0, in any process) skip for 60 s, while a listener
    that sets SO_REUSEADDR (Zenoh, asyncio, ``socket.create_server``) binds it at once.
    Datagram ports have no TIME_WAIT: they are the OS's choice as it is."""
    host = host.strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    if proto in _DATAGRAM:
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as sock:
                sock.bind((host, 0))
                return int(sock.getsockname()[1])
        except OSError:
            return None
    try:
        with socket.socket(family, socket.SOCK_STREAM) as server:
            server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            server.bind((host, 0))
            port = int(server.getsockname()[1])
            server.listen(1)
            _hold(server, family, host, port)
            return port
    except OSError:
        return None


def _hold(server: socket.socket, family: int, host: str, port: int) -> None:
    """Put ``port`` in TIME_WAIT (see :func:`free_port`); a failure only leaves it unheld."""
    target = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(host, host)
    with contextlib.suppress(OSError), socket.socket(family, socket.SOCK_STREAM) as client:
        client.settimeout(2.0)
        server.settimeout(2.0)
        client.connect((target, port))
        conn, _ = server.accept()
        conn.close()  # the listening side closes first: its end of the link waits in TIME_WAIT


def listen_endpoints(transport: TransportConfig) -> list[str]:
    """The endpoints a session of ``transport`` listens on (a client listens on none)."""
    cfg = transport.to_zenoh_config()
    mode = json.loads(cfg.get_json("mode"))
    endpoints = json.loads(cfg.get_json("listen/endpoints"))
    if isinstance(endpoints, dict):  # Zenoh's default: one list per mode
        endpoints = endpoints.get(mode) or []
    return [] if mode == "client" else [str(e) for e in endpoints]


def with_known_ports(transport: TransportConfig) -> TransportConfig:
    """``transport`` with every port-0 listen endpoint given a free port chosen here, so that
    the endpoint sim-server prints is the one Zenoh listens on (zenoh-python 1.10 cannot say
    which port it picked: its SessionInfo has no locators)."""
    endpoints = listen_endpoints(transport)
    resolved = []
    for endpoint in endpoints:
        m = _ANY_PORT.fullmatch(endpoint)
        port = free_port(m["host"], m["proto"]) if m else None
        if m and port is not None:
            endpoint = f"{m['proto']}/{m['host']}:{port}{m['rest'] or ''}"
        resolved.append(endpoint)
    if resolved == endpoints:
        return transport
    return dataclasses.replace(transport, listen=tuple(resolved))
