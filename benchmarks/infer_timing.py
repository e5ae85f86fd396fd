"""256 x 256 inference of the paper-size USI3D network: median / min of 6 timed calls.

    python benchmarks/infer_timing.py THREADS contig|cl [bf16]

Set (or unset) ``OMP_WAIT_POLICY`` in the environment before it starts: it is read when
torch loads. Prints one JSON line.
"""

import json
import os
import sys
import time

import torch

import liet

torch.set_num_threads(int(sys.argv[1]))
channels_last = sys.argv[2] == "cl"
bf16 = len(sys.argv) > 3 and sys.argv[3] == "bf16"
model = liet.create_model("usi3d").eval()
image = torch.rand(1, 3, 256, 256)
if channels_last:
    model = model.to(memory_format=torch.channels_last)
    image = image.contiguous(memory_format=torch.channels_last)
with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
    for _ in range(2):
        model.decompose(image)
    times = []
    for _ in range(6):
        t = time.perf_counter()
        model.decompose(image)
        times.append(time.perf_counter() - t)
times.sort()
print(json.dumps({"threads": int(sys.argv[1]), "layout": sys.argv[2], "dtype": "bf16" if bf16 else "fp32",
                  "wait_policy": os.environ.get("OMP_WAIT_POLICY", "default"),
                  "median_s": round(times[3], 3), "min_s": round(times[0], 3)}))
