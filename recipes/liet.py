#!/usr/bin/env python
"""Train LIET (LiDAR Intensity Enhanced Training) on image + LiDAR pairs.

LIET (the LIET paper, sec. 4) learns from image + LiDAR intensity pairs and unpaired
albedo / shade samples and decomposes a single image at inference. The objective is
eqs. 1-9 (:class:`liet.train.objectives.LIETObjective`); the ablations of Tables 3 and 4
are ``loss.*`` switches.

    python recipes/liet.py --config recipes/configs/liet_quick.yaml          # CPU-sized
    python recipes/liet.py --config recipes/configs/liet.yaml loss.vgg_weights=vgg19.pth
    python recipes/liet.py --config recipes/configs/liet_quick.yaml --demo   # make demo
    torchrun --nproc_per_node=2 recipes/liet.py --config recipes/configs/liet.yaml ...

Ablations: ``loss.aa=0`` (no L_AA), ``loss.instance_norm=false``,
``loss.grayscale=false``, ``loss.ilc=false`` (no ILC paths), ``loss.smooth=1``.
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

    sys.exit(main("liet"))
