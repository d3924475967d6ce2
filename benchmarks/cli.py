"""`hybrid-bench NAME [options]`: run one benchmark, a module ``benchmarks/NAME.py`` with a
``main(argv)``; ``hybrid-bench NAME --help`` shows its options without running it.

    hybrid-bench sim_steps --episodes 300
    hybrid-bench protocol_roundtrip --check

Every benchmark measures against a baseline in the same run and prints ratios (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import pkgutil
import sys
from pathlib import Path

import benchmarks
from protocol.program import ProgramParser, quiet_broken_pipe, version


def _summary(path: Path) -> str | None:
    """The first line of a benchmark module's docstring, or None when the module is not a
    benchmark (no top-level ``main``: a helper such as ``bare``). Read from the source, so that
    listing the benchmarks imports none of them (one imports torch)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    if not any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body):
        return None
    paragraph = (ast.get_docstring(tree) or "").strip().split("\n\n")[0]
    sentence = " ".join(paragraph.split())
    return sentence.split(". ")[0].rstrip(".")


def available() -> dict[str, str]:
    """Every benchmark by name, with its one-line summary."""
    found = {}
    for m in pkgutil.iter_modules(benchmarks.__path__):
        if m.name == "cli":
            continue
        summary = _summary(Path(benchmarks.__path__[0]) / f"{m.name}.py")
        if summary is not None:
            found[m.name] = summary
    return dict(sorted(found.items()))


def parser(names: dict[str, str]) -> argparse.ArgumentParser:
    ap = ProgramParser(prog="hybrid-bench", description=__doc__)
    ap.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    commands = ap.add_subparsers(title="benchmarks", dest="name", metavar="NAME", required=True)
    for name, summary in names.items():
        commands.add_parser(name, help=summary, add_help=False)
    return ap


@quiet_broken_pipe
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    names = available()
    if argv and argv[0] in names:  # the benchmark parses the rest itself (--help included)
        module = importlib.import_module(f"benchmarks.{argv[0]}")
        try:
            return int(module.main(argv[1:]) or 0)
        except ValueError as exc:  # bad input a benchmark found past its parser (a team, a file)
            print(f"hybrid-bench {argv[0]}: {exc}", file=sys.stderr)
            return 2
    parser(names).parse_args(argv)  # --help, --version, or a one-line usage error
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
