"""``python -m liet.train METHOD [--config FILE.yaml] [--demo] [key=value ...]``.

Trains any registered method (:mod:`liet.train.methods`); ``recipes/<name>.py`` is the
same command for the three built-in ones.
"""

import sys

from liet.threads import configure_threads, threads_from_argv

if __name__ == "__main__":  # the run's OpenMP settings, before torch is imported
    configure_threads(threads_from_argv(sys.argv[2:]))

from liet.train.methods import list_methods  # noqa: E402
from liet.train.recipe import main  # noqa: E402


def _cli(argv: list[str]) -> int:
    if not argv or argv[0].startswith("-"):
        print(f"usage: python -m liet.train METHOD [--config FILE.yaml] [--demo] [key=value ...]"
              f"\nmethods: {', '.join(list_methods())}", file=sys.stderr)
        return 2
    return main(argv[0], argv[1:])


if __name__ == "__main__":
    sys.exit(_cli(sys.argv[1:]))
