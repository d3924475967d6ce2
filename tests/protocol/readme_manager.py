"""A manager written from protocol/README.md alone: Zenoh and msgpack, nothing of this project.

    python readme_manager.py PREFIX MANAGER_ID LISTEN_ENDPOINT [STYLE]

It follows "Writing a manager in another language" step by step, as a manager in another
language would, and so checks that the README is enough. Its policy is ``drivers[seq % n]``
(from the hello), so the test can tell from the simulator's results that its answers were the
ones used. On SIGTERM it prints a JSON tally of what it saw and exits.

STYLE ``other-encoder`` sends what another msgpack library might: the keys in another order,
an extra field (which the README says receivers ignore), and ints in their widest encoding.
"""

from __future__ import annotations

import json
import signal
import sys
import threading

import msgpack
import zenoh

MAX_PAYLOAD = 256 * 1024


def main() -> int:
    prefix, manager_id, endpoint = sys.argv[1:4]
    other_encoder = sys.argv[4:] == ["other-encoder"]
    # 1. A session that reaches the simulator, multicast scouting off.
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    hellos: dict[str, dict] = {}
    tally = {"events": 0, "replies": 0, "terminal": 0, "goals": 0, "rejected": 0}
    lock = threading.Lock()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    with zenoh.open(config) as session:
        delegation_pubs: dict[str, zenoh.Publisher] = {}

        def unpack(payload: bytes) -> dict | None:
            if len(payload) > MAX_PAYLOAD:  # oversized
                return None
            try:
                m = msgpack.unpackb(
                    payload,
                    raw=False,
                    strict_map_key=True,
                    max_str_len=65536,
                    max_bin_len=65536,
                    max_array_len=32768,
                    max_map_len=256,
                    max_ext_len=0,
                )
            except Exception:  # malformed
                return None
            return m if isinstance(m, dict) and m.get("protocol") == 1 else None

        def hello_of(sim_id: str) -> dict | None:
            if sim_id not in hellos:  # 3. no hello yet: ask the simulator's queryable
                for reply in session.get(f"{prefix}/sim/{sim_id}/hello", timeout=2.0):
                    if reply.ok is not None:
                        h = unpack(reply.ok.payload.to_bytes())
                        if h is not None and h.get("type") == "hello":
                            hellos[sim_id] = h
            return hellos.get(sim_id)

        def on_hello(sample: zenoh.Sample) -> None:
            h = unpack(sample.payload.to_bytes())
            if h is not None and h.get("type") == "hello":
                with lock:
                    hellos[h["sim_id"]] = h

        def on_event(sample: zenoh.Sample) -> None:
            ev = unpack(sample.payload.to_bytes())
            with lock:
                if ev is None or ev.get("type") != "intervention":
                    tally["rejected"] += 1
                    return
                sim_id = ev["sim_id"]
                if str(sample.key_expr) != f"{prefix}/sim/{sim_id}/event":
                    tally["rejected"] += 1
                    return
                tally["events"] += 1
                if ev["terminal"]:  # 5. no answer; the episode is over
                    tally["terminal"] += 1
                    tally["goals"] += ev["outcome"] == "goal"
                    return
                hello = hello_of(sim_id)
                if hello is None:
                    tally["rejected"] += 1
                    return
                drivers = hello["drivers"]
                pub = delegation_pubs.get(sim_id)
                if pub is None:
                    pub = delegation_pubs[sim_id] = session.declare_publisher(
                        f"{prefix}/sim/{sim_id}/delegation",
                        congestion_control=zenoh.CongestionControl.BLOCK,
                    )
                # 4. the delegation, echoing episode, seq and run
                reply = {
                    "protocol": 1,
                    "type": "delegation",
                    "sim_id": sim_id,
                    "episode": ev["episode"],
                    "seq": ev["seq"],
                    "driver": drivers[ev["seq"] % len(drivers)],
                    "manager_id": manager_id,
                    "run": ev.get("run"),
                }
                if other_encoder:
                    reply = dict(reversed([*reply.items(), ("note", "from elsewhere")]))
                    packer = msgpack.Packer(use_bin_type=True)
                    body = b"".join(
                        packer.pack(k)
                        + (b"\xcf" + v.to_bytes(8, "big") if type(v) is int else packer.pack(v))
                        for k, v in reply.items()
                    )
                    pub.put(bytes([0x80 | len(reply)]) + body)
                else:
                    pub.put(msgpack.packb(reply))
                tally["replies"] += 1

        # 2. subscriptions, then the liveliness token
        session.declare_subscriber(f"{prefix}/sim/*/hello", on_hello)
        session.declare_subscriber(f"{prefix}/sim/*/event", on_event)
        token = session.liveliness().declare_token(f"{prefix}/alive/manager/{manager_id}")
        print("ready", flush=True)
        stop.wait(120)
        token.undeclare()
    print(json.dumps(tally), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
