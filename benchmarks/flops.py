#!/usr/bin/env python
"""FLOPs of a training iteration: liet's objectives against the USI3D reference.

    python benchmarks/flops.py [--crop 128 256] [--recipe METHOD ...] [--json]
    python benchmarks/flops.py --quick          # the quick presets (their model and loss)
    LIET_BENCH_SRC=/other/checkout python benchmarks/flops.py --quick   # another tree

Counts convolution and matrix-product FLOPs (``torch.utils.flop_counter.FlopCounterMode``,
as the reference's 1,647 / 6,590 GFLOP were counted) on the ``meta`` device, so nothing is
computed and a crop-256 count takes seconds. For each recipe: the D step (the objective's
``discriminator_terms`` and their backward) and the G step (``generator_terms``, the
discriminators frozen as ``GANTrainer.train_step`` freezes them), and how often each step
runs each network.

``reference`` is the work of one iteration of the public USI3D code (DreamtaleCore/USI3D
``trainer.py``: ``dis_update`` then ``gen_update``, IIW config), re-expressed with liet's
networks (same architecture and sizes) -- its *structure* only, which networks run on
what, in which step, with or without gradients:

- D step: ``E_R``, ``E_S``, ``E_I`` full encodings (the R and S styles unused), f_I;
  4 fakes ``x_RS, x_RI`` (G_R) and ``x_SR, x_SI`` (G_S), built with a graph but detached;
  ``calc_dis_loss(fake, real)`` per fake, i.e. D on the fake *and* on the real each time.
- G step: 3 encodings, f_I, merger; 3 within-domain reconstructions, 6 translations, their
  6 re-encodings, 6 cycle decodings; D on the 6 translations; the discriminators are not
  frozen, so their weight gradients are computed too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
if os.environ.get("LIET_BENCH_SRC"):  # count another source tree's objectives
    sys.path.insert(0, os.environ["LIET_BENCH_SRC"])

REFERENCE_GFLOP = {128: 1647.0, 256: 6590.0}  # measured on the reference (docs/reference.md)


def _meta_batch(crop: int):
    import torch

    with torch.device("meta"):
        return {k: torch.rand(1, c, crop, crop) for k, c in
                dict(image=3, lidar=1, mask=1, domain_albedo=3, domain_shade=3).items()}


def _count(fn, model):
    from bench import _CallCounter
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc, _CallCounter(model) as cc:
        fn()
    return fc.get_total_flops() / 1e9, dict(sorted(cc.calls.items()))


def reference_iteration(model, batch, style_dim: int, deduplicated: bool = False):
    """(d_step_fn, g_step_fn) doing the reference's work (see the module docstring).

    ``deduplicated``: the same iteration without the reference's redundant work -- each
    real scored once per discriminator (its loss repeated per fake, so loss and gradients
    are unchanged), the unused R / S style codes of the D step not encoded, and no
    discriminator weight gradients in the G step. What liet's usi3d objective should cost.
    """
    import torch

    def l1(a, b):
        return (a - b).abs().mean()

    def prior(sign):
        return torch.randn(1, style_dim, 1, 1, device="meta") + sign * 10

    def lsgan(outs, target):
        return sum(((o - target) ** 2).mean() for o in outs)

    def d_step():
        x_i = model.to_network(batch["image"])
        x_r = model.to_network(batch["domain_albedo"])
        x_s = model.to_network(batch["domain_shade"])
        if deduplicated:
            c_r, c_s = model.encode_content("R", x_r), model.encode_content("S", x_s)
        else:
            c_r, _ = model.encode("R", x_r)
            c_s, _ = model.encode("S", x_s)
        c_i, s_i = model.encode("I", x_i)
        codes = model.map_style("I", s_i)
        fakes = [("R", model.decode("R", c_s, prior(1)), x_r),
                 ("R", model.decode("R", c_i, codes["R"]), x_r),
                 ("S", model.decode("S", c_r, prior(-1)), x_s),
                 ("S", model.decode("S", c_i, codes["S"]), x_s)]
        if deduplicated:
            real = {"R": model.discriminate("R", x_r), "S": model.discriminate("S", x_s)}
            loss = sum(lsgan(model.discriminate(d, f.detach()), 0) + lsgan(real[d], 1)
                       for d, f, _ in fakes)
        else:
            loss = sum(lsgan(model.discriminate(d, f.detach()), 0)
                       + lsgan(model.discriminate(d, r), 1) for d, f, r in fakes)
        loss.backward()

    def g_step():
        if deduplicated:
            for p in model.discriminator_parameters():
                p.requires_grad_(False)
        x_i = model.to_network(batch["image"])
        x_r = model.to_network(batch["domain_albedo"])
        x_s = model.to_network(batch["domain_shade"])
        c_i, s_i = model.encode("I", x_i)
        c_r, s_r = model.encode("R", x_r)
        c_s, s_s = model.encode("S", x_s)
        codes = model.map_style("I", s_i)
        s_ri, s_si = codes["R"], codes["S"]
        z_r, z_s = prior(1), prior(-1)
        merged = model.merge_style(s_ri, s_si)
        loss = l1(model.decode("I", c_i, s_i), x_i) + l1(model.decode("S", c_r, s_r), x_r)
        loss = loss + l1(model.decode("R", c_s, s_s), x_s) + l1(merged, s_i)
        fakes = {"rs": ("R", c_s, z_r), "ri": ("R", c_i, s_ri), "ri~": ("R", c_i, z_r),
                 "sr": ("S", c_r, z_s), "si": ("S", c_i, s_si), "si~": ("S", c_i, z_s)}
        x = {k: model.decode(d, c, s) for k, (d, c, s) in fakes.items()}
        enc = {k: model.encode(fakes[k][0], v) for k, v in x.items()}
        for k, (c, s) in enc.items():
            loss = loss + l1(s, fakes[k][2]) + l1(c, fakes[k][1])
        loss = loss + l1(model.decode("R", enc["sr"][0], s_r), x_r)
        loss = loss + l1(model.decode("S", enc["rs"][0], s_s), x_s)
        for k in ("ri", "ri~", "si", "si~"):
            loss = loss + l1(model.decode("I", enc[k][0], s_i), x_i)
        for k, v in x.items():
            loss = loss + lsgan(model.discriminate(fakes[k][0], v), 1)
        loss.backward()

    return d_step, g_step


def count_recipe(recipe: str, crop: int, quick: bool = False) -> dict:
    """FLOPs of one iteration of ``recipe``'s objective; ``quick``: with the quick preset's
    networks and loss section (``recipes/configs/<recipe>_quick.yaml``)."""
    import torch
    from bench import _objective_factory, _replace_known, quick_loss_overrides

    import liet
    from liet.train import get_method

    batch = _meta_batch(crop)
    overrides = {}
    if quick:
        from liet.train.config import load_yaml

        overrides = load_yaml(get_method(recipe).preset_path("quick"))["model"]
    with torch.device("meta"):
        model = liet.create_model(get_method(recipe).model, **overrides)
    make, cfg = _objective_factory(recipe)
    if quick:
        cfg = _replace_known(cfg, quick_loss_overrides(recipe))
    obj = make(cfg)  # a VGG backbone of the objective follows its input to the meta device
    d_fn = lambda: sum(obj.discriminator_terms(model, batch).values()).backward()  # noqa: E731

    def g_fn():
        terms = obj.generator_terms(model, batch)
        total = sum(obj.weights[k] * v for k, v in terms.items())
        total.backward()

    d, d_calls = _count(d_fn, model)
    for p in model.discriminator_parameters():
        p.requires_grad_(False)
    g, g_calls = _count(g_fn, model)
    return {"recipe": recipe, "crop": crop, "d_step_gflop": d, "g_step_gflop": g,
            "total_gflop": d + g, "d_step_calls": d_calls, "g_step_calls": g_calls}


def count_reference(crop: int, deduplicated: bool = False) -> dict:
    import torch

    import liet

    batch = _meta_batch(crop)
    with torch.device("meta"):
        model = liet.create_model("usi3d")
    d_fn, g_fn = reference_iteration(model, batch, model.config["style_dim"], deduplicated)
    d, d_calls = _count(d_fn, model)
    g, g_calls = _count(g_fn, model)
    name = "reference, dedup." if deduplicated else "reference usi3d"
    return {"recipe": name, "crop": crop, "d_step_gflop": d, "g_step_gflop": g,
            "total_gflop": d + g, "d_step_calls": d_calls, "g_step_calls": g_calls,
            "reported_gflop": None if deduplicated else REFERENCE_GFLOP.get(crop)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--crop", type=int, nargs="+", default=[128, 256])
    from liet.train.methods import list_methods

    p.add_argument("--recipe", nargs="+", default=list_methods(), choices=list_methods(),
                   help="registered training methods (liet.train.methods)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quick", action="store_true",
                   help="the quick presets' networks and loss sections (crop 128; no reference rows)")
    a = p.parse_args(argv)
    rows = []
    if a.quick:
        crops = a.crop if a.crop != [128, 256] else [128]
        rows = [count_recipe(r, c, quick=True) for c in crops for r in a.recipe]
        if a.json:
            print(json.dumps(rows, indent=1))
            return 0
        for r in rows:
            print(f"{r['recipe']:8s} quick crop {r['crop']}: D step {r['d_step_gflop']:.2f}, "
                  f"G step {r['g_step_gflop']:.2f}, total {r['total_gflop']:.2f} GFLOP")
        return 0
    for crop in a.crop:
        ref = count_reference(crop)
        dedup = count_reference(crop, deduplicated=True)
        dedup["vs_reference"] = dedup["total_gflop"] / ref["total_gflop"] - 1
        rows += [ref, dedup]
        for r in a.recipe:
            row = count_recipe(r, crop)
            if r == "usi3d":
                row["vs_reference"] = row["total_gflop"] / ref["total_gflop"] - 1
                row["vs_deduplicated"] = row["total_gflop"] / dedup["total_gflop"] - 1
            rows.append(row)
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'iteration':18s} {'crop':>4s} {'D step':>9s} {'G step':>9s} {'total':>9s}  "
          "vs reference (vs dedup.)")
    for r in rows:
        vs = (f"{100 * r['vs_reference']:+.2f} %" if "vs_reference" in r else
              f"(reported {r['reported_gflop']:.0f})" if r.get("reported_gflop") else "")
        if "vs_deduplicated" in r:
            vs += f" ({100 * r['vs_deduplicated']:+.2f} %)"
        print(f"{r['recipe']:18s} {r['crop']:4d} {r['d_step_gflop']:9.1f} {r['g_step_gflop']:9.1f} "
              f"{r['total_gflop']:9.1f}  {vs}")
    print("\nnetwork calls per step (D step | G step):")
    for r in rows:
        if r["crop"] != a.crop[0]:
            continue
        names = sorted(set(r["d_step_calls"]) | set(r["g_step_calls"]))
        cells = [f"{n} {r['d_step_calls'].get(n, 0)}|{r['g_step_calls'].get(n, 0)}" for n in names]
        print(f"  {r['recipe']:16s} " + ", ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
