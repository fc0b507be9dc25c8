"""The ``robot3`` command line: subcommands build, example (and, as they land, run, list, plot, info, sweep)."""
from __future__ import annotations

import argparse
import sys


def _cmd_build(args: argparse.Namespace) -> int:
    from cosim.build import build_all

    build_all(force=args.force, only=args.only)
    return 0


def _cmd_example(args: argparse.Namespace) -> int:
    from controller.codegen import run_example

    return run_example()


def make_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robot3`` (one sub-parser per subcommand)."""
    p = argparse.ArgumentParser(prog="robot3", description="Robot III posture control: build, run, inspect")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="generate and compile the controller C, the pneumatics C and the FMUs")
    b.add_argument("--force", action="store_true", help="rebuild even if outputs are up to date")
    b.add_argument("--only", action="append", help="build only this step (repeatable)")
    b.set_defaults(func=_cmd_build)
    e = sub.add_parser("example", help="build the controller library and run its C example control loop")
    e.set_defaults(func=_cmd_example)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``robot3`` console script."""
    args = make_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
