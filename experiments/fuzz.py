"""Fuzz the protocol decoder: whatever bytes arrive, a decoder returns a message or raises
``ProtocolError``, never anything else, and never slowly.

    python -m experiments.fuzz                        # 100,000 hypothesis inputs (+ atheris)
    python -m experiments.fuzz --inputs 2000 --no-atheris      # what CI runs (tests/deploy)

Inputs mix four generators, because random bytes alone almost never get past the msgpack
unpacker: arbitrary bytes, valid messages with byte-level mutations (flip, insert, delete,
truncate), valid messages with fields replaced by arbitrary msgpack values or removed, and
arbitrary msgpack documents. Every input goes through every decoder. A "hang" is any input
slower than ``--slow-ms`` (reported with its size); a crash is any other exception.
atheris (coverage-guided, libFuzzer) runs afterwards for the same number of inputs when it
is importable; it is not a project dependency, so it is skipped where it does not install.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.codec import (
    decode,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
)
from protocol.errors import CODES, ProtocolError
from protocol.messages import Delegation, ErrorMessage, Intervention, make_hello
from protocol.program import ProgramParser, count, positive
from protocol.vocabulary import CUES

DECODERS = (decode, decode_intervention, decode_delegation, decode_hello, decode_error)


def _event(seq: int, terminal: bool = False) -> Intervention:
    cues = ("goal",) if terminal else (("start",) if seq == 0 else ("speed",))
    return Intervention(
        sim_id="sim-0",
        episode=3,
        seed=1237,
        task="left",
        seq=seq,
        step=seq * 7,
        t=seq * 0.7,
        cues=cues,
        onsets={cues[0]: 1},
        driver=None if seq == 0 else "ai",
        obs=tuple(float(i) + 0.5 * seq for i in range(12)),
        terminal=terminal,
        outcome="goal" if terminal else None,
    )


#: One valid message of every type: the seeds that mutations start from.
VALID: tuple[bytes, ...] = (
    make_hello(
        "sim-0",
        team="night1_colorblind1",
        drivers=("human", "ai"),
        tasks=("left", "right", "straight"),
        obs_names=[f"x{i}" for i in range(12)],
        obs_units=["m"] * 12,
    ).encode(),
    _event(0).encode(),
    _event(5).encode(),
    _event(9, terminal=True).encode(),
    Delegation("sim-0", 3, 5, "ai", "manager-0").encode(),
    ErrorMessage("sim-0", "field", "bad driver", 3, 5, "manager-0").encode(),
)


@dataclass
class FuzzStats:
    inputs: int = 0
    decoded: int = 0  # (input, decoder) pairs that returned a message
    rejected: int = 0  # (input, decoder) pairs that raised ProtocolError
    crashes: list[str] = field(default_factory=list)
    slow: list[str] = field(default_factory=list)
    max_ms: float = 0.0
    seconds: float = 0.0


def check_input(data: bytes, stats: FuzzStats, slow_ms: float) -> None:
    """Every decoder on ``data``: count outcomes, keep anything but a ProtocolError."""
    stats.inputs += 1
    t0 = time.perf_counter()
    for decoder in DECODERS:
        try:
            decoder(data)
            stats.decoded += 1
        except ProtocolError as exc:
            stats.rejected += 1
            if exc.code not in CODES or "\n" in exc.message:
                stats.crashes.append(f"{decoder.__name__}: bad ProtocolError {exc!r}")
        except Exception as exc:  # the bug this hunts
            stats.crashes.append(f"{decoder.__name__}({data[:64]!r}...): {exc!r}")
    ms = (time.perf_counter() - t0) * 1000
    stats.max_ms = max(stats.max_ms, ms)
    if ms > slow_ms:
        stats.slow.append(f"{ms:.1f} ms on {len(data)} bytes")


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    data = bytearray(draw(st.sampled_from(VALID)))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(("flip", "insert", "delete", "truncate", "set")))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "set" and data:
            data[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete" and data:
            del data[pos : pos + draw(st.integers(1, 8))]
        elif op == "truncate":
            del data[pos:]
    return bytes(data)


_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.binary(max_size=10),
    st.sampled_from(CUES),
)
msgpack_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=20,
)


@st.composite
def corrupted_fields(draw: st.DrawFn) -> bytes:
    m = msgpack.unpackb(draw(st.sampled_from(VALID)))
    for key in draw(st.lists(st.sampled_from(sorted(m)), min_size=1, max_size=4)):
        if draw(st.booleans()):
            m[key] = draw(msgpack_values)
        else:
            m.pop(key, None)
    if draw(st.booleans()):
        m[draw(st.text(max_size=8))] = draw(msgpack_values)
    return msgpack.packb(m)


INPUTS = st.one_of(
    st.binary(max_size=2048),
    mutated(),
    corrupted_fields(),
    msgpack_values.map(msgpack.packb),
)


def run_hypothesis(n: int, slow_ms: float = 250.0, seed: int = 0) -> FuzzStats:
    """``n`` hypothesis inputs through every decoder (no example database: no files left)."""
    stats = FuzzStats()

    @settings(
        max_examples=n,
        deadline=None,
        database=None,
        derandomize=False,
        suppress_health_check=list(HealthCheck),
    )
    @given(INPUTS)
    def one(data: bytes) -> None:
        check_input(data, stats, slow_ms)

    from hypothesis import seed as hseed

    t0 = time.perf_counter()
    hseed(seed)(one)()
    stats.seconds = time.perf_counter() - t0
    return stats


def run_atheris(n: int, slow_ms: float) -> tuple[int, str]:
    """atheris in a child process (libFuzzer takes over the process it runs in), seeded with
    the valid messages, coverage on ``protocol`` and ``msgpack`` only; (exit code, summary)."""
    code = (
        "import sys, atheris\n"
        "with atheris.instrument_imports(include=['protocol', 'msgpack']):\n"
        "    import protocol.codec\n"
        "from experiments import fuzz\n"
        "stats = fuzz.FuzzStats()\n"
        "def one(data):\n"
        f"    fuzz.check_input(bytes(data), stats, {slow_ms})\n"
        "    if stats.crashes or stats.slow:\n"
        "        raise RuntimeError((stats.crashes + stats.slow)[0])\n"
        "seeds = __import__('tempfile').mkdtemp()\n"
        "for i, v in enumerate(fuzz.VALID):\n"
        "    open(f'{seeds}/{i}', 'wb').write(v)\n"
        f"atheris.Setup([sys.argv[0], '-runs={n}', '-max_len=4096', seeds], one)\n"
        "atheris.Fuzz()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    lines = (proc.stdout + proc.stderr).splitlines()
    keep = [ln for ln in lines if "DONE" in ln or ln.startswith(("Done ", "==", "Traceback"))]
    if proc.returncode:
        keep += lines[-20:]
    return proc.returncode, "\n".join(keep)


def main(argv: list[str] | None = None) -> int:
    ap = ProgramParser(prog="fuzz", description=__doc__.split("\n\n")[0])
    ap.add_argument("--inputs", type=positive(int), default=100_000)
    ap.add_argument("--seed", type=count, default=0)
    ap.add_argument(
        "--slow-ms", type=positive(float), default=250.0, help="an input slower is a hang"
    )
    ap.add_argument("--no-atheris", action="store_true")
    args = ap.parse_args(argv)
    s = run_hypothesis(args.inputs, args.slow_ms, args.seed)
    print(
        f"fuzz (hypothesis): {s.inputs} inputs x {len(DECODERS)} decoders in {s.seconds:.1f} s: "
        f"{s.decoded} decoded, {s.rejected} rejected, {len(s.crashes)} crashes, "
        f"{len(s.slow)} slow (max {s.max_ms:.2f} ms)"
    )
    for line in (s.crashes + s.slow)[:10]:
        print("  " + line)
    code = 0 if not s.crashes and not s.slow else 1
    if not args.no_atheris:
        try:
            import atheris  # noqa: F401
        except ImportError:
            print("fuzz (atheris): not installed, skipped")
        else:
            rc, summary = run_atheris(args.inputs, args.slow_ms)
            print(f"fuzz (atheris): {args.inputs} runs, exit {rc}")
            print("  " + summary.replace("\n", "\n  "))
            code = code or rc
    return code


if __name__ == "__main__":
    sys.exit(main())
