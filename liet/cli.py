"""The ``liet`` console script: one parser, sub-commands contributed by each package.

Each package that offers commands has a private ``_cli.py`` with
``register(subparsers)``; a sub-command's handler takes the parsed namespace and
returns an exit status. :func:`main` adds what every command shares: plugins (user
modules that register parts or models, see :func:`load_plugins`), the torch thread
count of the commands that run models (``--threads``), and a one-line message with exit
status 130 instead of a traceback on Ctrl-C.
"""

from __future__ import annotations

import os
import sys

from liet.threads import configure_threads


def _argv_threads(argv: list[str], default: int = 1) -> int:
    """``--threads N`` of a command line (``default``, the commands' default, if absent or
    unreadable: the parser reports it)."""
    for i, a in enumerate(argv):
        text = a.split("=", 1)[1] if a.startswith("--threads=") else (
            argv[i + 1] if a == "--threads" and i + 1 < len(argv) else None)
        if text is not None:
            try:
                return max(0, int(text))
            except ValueError:
                return default
    return default


# The OpenMP wait policy of the command's thread count (liet/threads.py), set before torch
# is imported: threads that spin while waiting slow every forward pass down several times on
# a CPU shared with other work (docs/reference.md, "Threads"). The environment wins.
if "torch" not in sys.modules:  # imported by the console script (not as a library)
    configure_threads(_argv_threads(sys.argv[1:]))

import argparse  # noqa: E402
import importlib  # noqa: E402
import importlib.metadata  # noqa: E402
import importlib.util  # noqa: E402
from collections.abc import Iterable  # noqa: E402
from pathlib import Path  # noqa: E402

from liet import __version__  # noqa: E402

__all__ = [
    "DEFAULT_THREADS",
    "PLUGIN_GROUP",
    "PluginError",
    "add_plugin_option",
    "add_threads_option",
    "build_parser",
    "load_plugins",
    "main",
]

# Packages contributing sub-commands, in the order they appear in --help.
_COMMAND_MODULES = (
    "liet.data._cli",
    "liet.models._cli",
    "liet.eval._cli",
    "liet.eval.iqa._cli",
    "liet.inference._cli",
)

#: Entry-point group of installed plugins: each entry point names a module that is
#: imported before a command that builds models runs (e.g. one that registers a part).
PLUGIN_GROUP = "liet.plugins"

#: Torch CPU threads of ``liet eval`` / ``liet decompose`` unless ``--threads`` says
#: otherwise: measured fastest for the zoo's models on a CPU shared with other work
#: (docs/reference.md, "Threads").
DEFAULT_THREADS = 1


class PluginError(ImportError):
    """A plugin module could not be imported; the message names it and the cause."""


def _import_file(path: Path) -> None:
    path = path.resolve()
    for mod in list(sys.modules.values()):
        if getattr(mod, "__file__", None) and Path(mod.__file__).resolve() == path:
            return  # already imported (e.g. by the caller): do not register twice
    name = path.stem
    if name in sys.modules:
        name = f"liet_plugin_{abs(hash(str(path)))}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError(f"--plugin {path}: not a Python module file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise


def _import_one(spec: str) -> None:
    """Import a module name (found on sys.path or in the current folder) or a .py file."""
    try:
        if spec.endswith(".py") or os.sep in spec or "/" in spec:
            path = Path(spec)
            if not path.is_file():
                raise PluginError(f"--plugin {spec}: no such file")
            _import_file(path)
            return
        added = os.getcwd() not in sys.path
        if added:  # like `python -m`: a module in the current folder is found
            sys.path.insert(0, os.getcwd())
        try:
            importlib.import_module(spec)
        finally:
            if added:
                sys.path.remove(os.getcwd())
    except PluginError:
        raise
    except ModuleNotFoundError as e:
        raise PluginError(
            f"--plugin {spec}: no module named {e.name!r} (give an importable module name "
            "or the path of a .py file)"
        ) from e
    except Exception as e:
        first = (str(e).strip().splitlines() or [""])[0]
        raise PluginError(f"--plugin {spec}: importing it failed: {type(e).__name__}: {first}") from e


def load_plugins(modules: Iterable[str] = (), *, entry_points: bool = True) -> list[str]:
    """Import plugin modules, so that the parts and models they register can be built.

    A checkpoint whose config names a part registered by user code (``@ENCODERS.register``
    in ``my_parts.py``, say) can only be rebuilt once that code ran. ``liet`` imports

    - every entry point of the group :data:`PLUGIN_GROUP` (``liet.plugins``) of the
      installed packages, e.g. in a plugin's ``pyproject.toml``::

          [project.entry-points."liet.plugins"]
          my_parts = "my_package.parts"

    - and each ``--plugin MODULE`` of the command line: a module name (importable, or a
      ``MODULE.py`` in the current folder) or the path of a ``.py`` file.

    Args:
        modules: module names or ``.py`` paths.
        entry_points: also load the installed entry points.

    Returns:
        What was imported (entry-point values, then ``modules``).

    Raises:
        PluginError: a module that cannot be found or fails to import.
    """
    loaded: list[str] = []
    if entry_points:
        for ep in importlib.metadata.entry_points(group=PLUGIN_GROUP):
            try:
                ep.load()
            except Exception as e:
                first = (str(e).strip().splitlines() or [""])[0]
                raise PluginError(
                    f"plugin entry point {ep.name!r} ({ep.value}, group {PLUGIN_GROUP}) failed "
                    f"to load: {type(e).__name__}: {first}"
                ) from e
            loaded.append(ep.value)
    for spec in modules:
        _import_one(spec)
        loaded.append(spec)
    return loaded


def add_plugin_option(p: argparse.ArgumentParser) -> None:
    """``--plugin MODULE`` (repeatable) on a command that builds models."""
    p.add_argument(
        "--plugin", action="append", default=[], metavar="MODULE", dest="plugins",
        help="import this module first (a name, or a .py file) so that the parts or models "
             "it registers can be built, e.g. a checkpoint's custom encoder; repeatable. "
             f"Installed entry points of the group {PLUGIN_GROUP!r} load too",
    )
    p.set_defaults(uses_plugins=True)


def add_threads_option(p: argparse.ArgumentParser, default: int = DEFAULT_THREADS) -> None:
    """``--threads N``: torch CPU threads for the command (0 = torch's default)."""

    def count(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
        return v

    p.add_argument(
        "--threads", type=count, default=default, metavar="N",
        help=f"torch CPU threads (default {default}: measured fastest for these models on a "
             "shared CPU; 0 = torch's default, one per core)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="liet", description="Unsupervised intrinsic image decomposition model zoo."
    )
    parser.add_argument("--version", action="version", version=f"liet {__version__}")
    parser.add_argument(
        "--plugin", action="append", default=[], metavar="MODULE", dest="top_plugins",
        help="import a module that registers parts or models before the command runs "
             "(also accepted after the command name)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod_name in _COMMAND_MODULES:
        importlib.import_module(mod_name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = f"liet {args.command}"
    plugins = [*args.top_plugins, *getattr(args, "plugins", [])]
    try:
        load_plugins(plugins, entry_points=getattr(args, "uses_plugins", False))
    except PluginError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    threads = getattr(args, "threads", 0)
    if threads:
        import torch

        previous = torch.get_num_threads()
        torch.set_num_threads(threads)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    finally:
        if threads:
            torch.set_num_threads(previous)  # main() may run inside a longer process


if __name__ == "__main__":
    sys.exit(main())
