#!/usr/bin/env python
"""Train USI3D (unsupervised single-image intrinsic decomposition), the image-only baseline.

USI3D (Liu et al., CVPR 2020) learns from images and unpaired albedo / shade samples; the
objective is the reference's (IIW-config weights, smoothness on; docs/reference.md) with
the reference's bugs fixed (:class:`liet.train.objectives.USI3DObjective`). It never
reads the LiDAR maps.

    python recipes/usi3d.py --config recipes/configs/usi3d_quick.yaml        # CPU-sized
    python recipes/usi3d.py --config recipes/configs/usi3d.yaml              # paper settings
    torchrun --nproc_per_node=2 recipes/usi3d.py --config recipes/configs/usi3d.yaml

The method is registered in ``liet/train/methods.py``; this script only runs it.
"""

import os
import sys

if __name__ == "__main__":
    # The one guard of every recipe script (recipes/README.md): run as a script, this
    # folder heads sys.path and liet.py here would shadow the liet package; the checkout's
    # root takes its place, so `liet` is this checkout's package, installed or not.
    if os.path.realpath(sys.path[0] or os.curdir) == os.path.dirname(os.path.realpath(__file__)):
        sys.path[0] = os.path.dirname(os.path.dirname(os.path.realpath(__file__)))
    # The OpenMP wait policy and thread count of this run's thread count, set before torch
    # is imported (liet/threads.py: sleeping threads for one-thread runs beside others).
    from liet.threads import configure_threads, threads_from_argv

    configure_threads(threads_from_argv(sys.argv[1:]))
    from liet.train.recipe import main

    sys.exit(main("usi3d"))
