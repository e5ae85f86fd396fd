#!/usr/bin/env python
"""Train IID-LI (intrinsic image decomposition with LiDAR intensity).

IID-LI (Sato et al., CVPR 2023) feeds the image together with the densified LiDAR
intensity to one fully shared network, at training and at inference; its objective is
USI3D's on that 4-channel image domain plus the intensity-consistency and densification
losses (:class:`liet.train.objectives.IIDLIObjective`, docs/reference.md).

    python recipes/iid_li.py --config recipes/configs/iid_li_quick.yaml      # CPU-sized
    python recipes/iid_li.py --config recipes/configs/iid_li.yaml            # paper settings
    torchrun --nproc_per_node=2 recipes/iid_li.py --config recipes/configs/iid_li.yaml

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

    sys.exit(main("iid_li"))
