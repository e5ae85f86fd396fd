"""The ``liet`` console script: one parser, sub-commands contributed by each package.

Each package that offers commands has a private ``_cli.py`` with
``register(subparsers)``; a sub-command's handler takes the parsed namespace and
returns an exit status.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Packages contributing sub-commands, in the order they appear in --help.
_COMMAND_MODULES = (
    "liet.data._cli",
    "liet.models._cli",
    "liet.eval._cli",
    "liet.inference._cli",
    "liet.iqa._cli",
    "liet.train._cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="liet", description="Unsupervised intrinsic image decomposition model zoo."
    )
    from liet import __version__

    parser.add_argument("--version", action="version", version=f"liet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod_name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(mod_name)
        except ModuleNotFoundError as e:
            if e.name and mod_name.startswith(e.name):  # that package offers no commands
                continue
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
