"""The ``irdepth`` command line.

Each subcommand lives in its own module of this package and exposes ``add_parser(subparsers)``
and ``run(args) -> int``. Errors that come from bad arguments or bad input are raised as
:class:`irdepth.errors.InputError` (or ``RigError``) and printed as one line, exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from irdepth import __version__
from irdepth.errors import InputError
from irdepth.rig import RigError

# Order is the order of ``irdepth --help``.
COMMANDS = ["demo", "simulate", "reconstruct", "eval", "inspect", "calibrate"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="irdepth", description="Depth and texture of moving scenes from structured IR light.")
    p.add_argument("--version", action="version", version=f"irdepth {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"irdepth.cli.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"irdepth.cli.{name}":
                continue  # that subcommand is not part of this build
            raise
        sp = mod.add_parser(sub)
        sp.set_defaults(_run=mod.run)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    warnings.simplefilter("default")
    warnings.formatwarning = lambda m, c, *a, **k: f"irdepth: warning: {m}\n"
    try:
        return int(args._run(args) or 0)
    except (InputError, RigError) as e:
        print(f"irdepth {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`): nothing to say
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as e:  # a path that cannot be read or written: one line naming it
        where = f"{e.filename}: " if e.filename else ""
        print(f"irdepth {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"irdepth {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
