"""The ``hdc-pin`` command line (documented in docs/formats.md): the top layer, imported by nothing.

One module per command group (:mod:`.plan`, :mod:`.check`, :mod:`.timing`,
:mod:`.reach`, :mod:`.bench`), each adding its subcommands to the parser with
the function that runs them; the shared argument checks are in :mod:`.args`.
Only argparse is imported to build the parser: ``hdc-pin --help`` stays fast.

Exit codes: 0 done; 1 ran but the goal was not reached (``plan``) or a
``verify`` threshold was exceeded; 2 bad input, with one line on stderr
that names the problem and no output file created or overwritten.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from ..exceptions import HdcPinError
from ..version import __version__
from . import bench, check, plan, reach, timing
from .args import ArgumentParser


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand; each carries its function as ``args.run``."""
    parser = ArgumentParser(prog="hdc-pin", description="Reactionless path planning by holonomic distribution control.")
    parser.add_argument("--version", action="version", version=f"hdc-pin {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    plan.add_parsers(sub)
    check.add_parsers(sub)
    timing.add_parsers(sub)
    reach.add_reach_parser(sub)
    p = sub.add_parser("bench", help="benchmarks")
    group = p.add_subparsers(dest="bench", required=True, parser_class=ArgumentParser)
    reach.add_bench_reach_parser(group)
    bench.add_parsers(group)
    return parser


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--segments -3:1.1,...`` -> ``--segments=-3:1.1,...`` (argparse would take it for an option; also
    ``--rate -inf`` and the other number flags whose bad values are reported by name)."""
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in ("--segments", "--target", "--rate", "--point-spacing", "--max-attitude-deviation"):
            value = next(it, None)
            out.append(arg if value is None else f"{arg}={value}")
        else:
            out.append(arg)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    except SystemExit as e:  # --help, --version, usage errors
        return int(e.code or 0)
    try:
        return args.run(args)
    except HdcPinError as e:
        message = " ".join(str(e).split())  # one line, whatever the cause
        print(f"hdc-pin: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hdc-pin: interrupted", file=sys.stderr)
        return 130


def main_entry() -> None:
    """Console-script entry point: ``sys.exit(main())``."""
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. piped into `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 0
    sys.exit(code)
