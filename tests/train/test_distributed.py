"""The process group's lifetime under torchrun (two gloo processes on the CPU)."""

from __future__ import annotations

import os
import subprocess
import sys

# Each rank joins the group as the recipes do, then imports torchvision as L_VGG does (after
# the group exists), names the functions whose default arguments hold the group, leaves the
# group and lists its threads that are gloo's.
_SCRIPT = """
import os
import inspect
import torch
import torch.distributed as dist
from liet.train.distributed import all_reduce_mean, destroy_distributed, init_distributed

env = init_distributed("cpu")
import torchvision  # noqa: F401  (imports torch._dynamo, hence torch.distributed.nn.functional)
import torch.distributed.nn.functional as fn
holding = sorted(name for name, f in inspect.getmembers(fn, inspect.isfunction)
                 if any(isinstance(d, dist.ProcessGroup) for d in f.__defaults__ or ()))
print(f"rank {env.rank} defaults holding the group: {holding}")
all_reduce_mean(env, torch.ones(2))
destroy_distributed()
names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
print(f"rank {env.rank} gloo threads after destroy: {sorted(n for n in names if 'gloo' in n)}")
"""


def test_leaving_the_group_stops_its_threads_even_after_a_late_torchvision_import(tmp_path):
    """No default argument captures the live group, and destroy_distributed frees it: no gloo
    thread runs on to interpreter exit, where the group's late teardown used to abort a
    finished run now and then (exit -6). (Threads are listed through Linux's /proc, as the
    recipe tests' process checks are.)"""
    script = tmp_path / "rank.py"
    script.write_text(_SCRIPT)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_"))}
    env["OMP_NUM_THREADS"] = "1"
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                           "--nproc_per_node=2", str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for rank in (0, 1):
        assert f"rank {rank} defaults holding the group: []" in proc.stdout, proc.stdout
        assert f"rank {rank} gloo threads after destroy: []" in proc.stdout, proc.stdout
