"""A TCP relay that delays every byte by a fixed time each way: a link's latency in user space.

    python -m experiments.delay_relay --listen 10.77.1.1:7447 --listen 10.77.2.1:7447 \
        --to 127.0.0.1:7447 --delay-ms 2

For the kernels without ``tc netem`` (``CONFIG_NET_SCH_NETEM`` off): ``hybrid-bench scale
--hosts netns --delay-by relay`` runs it on the hub, in front of the router, so that every
program's connection (the manager's and each simulator's) crosses it. Each chunk read is
written on to the other side ``delay`` seconds after it arrived, in order, with no bandwidth
limit: a constant one-way latency per hop, as a long link gives. It is a Python process on the
same cores, so it costs CPU and adds its own forwarding time: its 0 ms arm, in the same run, is
the baseline that the delayed arms are compared with. Prints ``relay: ready`` once it listens;
SIGINT or SIGTERM stop it.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"HOST:PORT, got {text!r}")
    return host, int(port)


async def _pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: float) -> None:
    """Copy ``reader`` to ``writer``, each chunk ``delay`` seconds after it was read."""
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

    async def write() -> None:
        while True:
            due, data = await queue.get()
            if not data:
                break
            wait = due - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()

    writing = asyncio.create_task(write())
    try:
        while data := await reader.read(65536):
            queue.put_nowait((loop.time() + delay, data))
    except OSError:  # a reset, a broken pipe, a network error: this direction ends
        pass
    queue.put_nowait((0.0, b""))
    with contextlib.suppress(OSError):
        await writing
    with contextlib.suppress(Exception):
        writer.close()


async def _serve(listen: list[tuple[str, int]], to: tuple[str, int], delay: float) -> None:
    async def connection(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection(*to)
        except OSError:
            writer.close()
            return
        await asyncio.gather(_pump(reader, up_writer, delay), _pump(up_reader, writer, delay))

    servers = [await asyncio.start_server(connection, host, port) for host, port in listen]
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    print("relay: ready", file=sys.stderr, flush=True)
    await stop.wait()
    for server in servers:
        server.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="delay_relay", description=__doc__.split("\n\n")[0])
    ap.add_argument("--listen", type=_host_port, action="append", required=True)
    ap.add_argument("--to", type=_host_port, required=True)
    ap.add_argument("--delay-ms", type=float, default=0.0)
    args = ap.parse_args(argv)
    try:
        asyncio.run(_serve(args.listen, args.to, args.delay_ms / 1000.0))
    except OSError as exc:  # e.g. --listen on an address in use or not this host's
        print(f"delay_relay: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
