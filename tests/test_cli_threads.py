"""The console script and the recipe scripts set the OpenMP policy of their thread count
before torch is imported (liet/threads.py)."""

import os
import subprocess
import sys

from liet.cli import _argv_threads

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_argv_threads():
    assert _argv_threads(["eval", "--threads", "2"]) == 2
    assert _argv_threads(["decompose", "--threads=0"]) == 0
    assert _argv_threads(["eval"]) == 1
    assert _argv_threads(["eval", "--threads", "x"]) == 1


def _omp(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OMP_")}
    env["PYTHONPATH"] = REPO
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=REPO, check=True)
    return out.stdout.strip()


def test_console_script_policy_follows_threads():
    show = "import os; print(os.environ.get('OMP_WAIT_POLICY'), os.environ.get('OMP_NUM_THREADS'))"
    one = _omp(f"import sys; sys.argv = ['liet', 'eval']; import liet.cli; {show}")
    two = _omp(f"import sys; sys.argv = ['liet', 'eval', '--threads', '2']; import liet.cli; {show}")
    assert one == "PASSIVE 1" and two == "None 2"
    assert "torch" not in _omp("import sys; sys.argv = ['liet']; import liet.cli; "
                               "print(' '.join(m for m in sys.modules if m == 'torch'))")
