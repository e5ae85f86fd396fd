"""The G step's reuse of the D step's generator outputs changes nothing but the work done.

``GANTrainer.train_step`` records the D step's no-grad generator-side calls (with a
graph) and returns them to identical G-step calls (liet.train.reuse). Trained with and
without it from the same state, every loss and every parameter must agree bit for bit in
float32, for each of the three objectives.
"""

from __future__ import annotations

import pytest
import torch
from torch import nn

import liet
from liet.models import model_config
from liet.train import GANTrainer, get_method
from liet.train.distributed import DistEnv
from liet.train.reuse import GeneratorReuse, generator_parts
from tests.train._helpers import TINY_MODEL


def _batch(size: int = 32) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    mask = (torch.rand(1, 1, size, size, generator=g) < 0.3).float()
    return {
        "image": torch.rand(1, 3, size, size, generator=g),
        "lidar": torch.rand(1, 1, size, size, generator=g) * mask,
        "mask": mask,
        "domain_albedo": torch.rand(1, 3, size, size, generator=g),
        "domain_shade": torch.rand(1, 3, size, size, generator=g),
    }


def _trainer(name: str, reuse: bool, precision: str = "fp32") -> GANTrainer:
    """A GANTrainer set up without data or run directory (as benchmarks/bench.py does)."""
    method = get_method(name)
    loss = {"vgg": 0.0} if name == "liet" else {}
    model = model_config(method.model, {**TINY_MODEL, "dis_n_layer": 2})
    cfg = method.config_class(precision=precision, device="cpu", progress=False, model=model,
                              loss=method.loss(**loss))
    tr = GANTrainer(cfg, method)
    tr.env = DistEnv(device=torch.device("cpu"))
    torch.manual_seed(0)
    tr.build_networks()
    tr.reuse_generator_outputs = reuse
    return tr


def _train(tr: GANTrainer, steps: int) -> list[dict[str, float]]:
    b = _batch()
    torch.manual_seed(1)  # the objectives' random styles and hold-out draws
    return [tr.train_step(b) for _ in range(steps)]


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_reuse_trains_bit_for_bit_like_recomputing(name):
    plain, reusing = _trainer(name, False), _trainer(name, True)
    logs_plain, logs_reuse = _train(plain, 2), _train(reusing, 2)
    assert logs_plain == logs_reuse
    for (n, a), b in zip(plain.model.named_parameters(), reusing.model.parameters()):
        assert torch.equal(a, b), n
    # reused per step: usi3d E_I (content, style), f_I, x_RI, x_SI and the R, S contents;
    # liet also E_L, f_L and its four other translations; iid_li the densified LiDAR and
    # the R, S contents (its image input is built from the densifier's output outside any
    # network, so the G step's copy carries a graph and is computed anew)
    assert reusing._reuse.hits >= 2 * {"usi3d": 7, "iid_li": 3, "liet": 12}[name]
    # the model is left as it was: no wrapped forward outside a step
    assert not any("forward" in vars(m) for m in reusing.model.modules())


def test_reuse_under_bf16_autocast_only_rounds_differently():
    """In bf16 the reused outputs' weight gradients are summed in float32 rather than in
    bfloat16 (they come from the D step's autocast region): the first step's losses are
    equal, and the parameters after it agree to the size of one Adam step's rounding."""
    plain, reusing = _trainer("liet", False, "bf16"), _trainer("liet", True, "bf16")
    (first_plain,), (first_reuse,) = _train(plain, 1), _train(reusing, 1)
    assert first_plain == first_reuse
    for a, b in zip(plain.model.parameters(), reusing.model.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=3e-4)


def test_replay_needs_the_same_inputs_and_keeps_the_graph():
    model = liet.create_model("usi3d", **TINY_MODEL)
    reuse = GeneratorReuse(model)
    x = torch.rand(1, 3, 32, 32) * 2 - 1
    other = torch.rand(1, 3, 32, 32) * 2 - 1
    with reuse.step():
        with reuse.record(), torch.no_grad():
            c_d = model.encode_content("I", x)
            s_d = model.encode_style("I", x)
            codes_d = model.map_style("I", s_d)
        assert not c_d.requires_grad and not codes_d["R"].requires_grad  # what no_grad gives
        with reuse.replay():
            c = model.encode_content("I", x.clone())      # equal values: replayed
            s = model.encode_style("I", x)
            codes = model.map_style("I", s)                # its input was replayed: replayed
            c_other = model.encode_content("I", other)     # other values: computed
        assert reuse.hits == 3
        assert torch.equal(c, c_d) and torch.equal(codes["R"], codes_d["R"])
        assert not torch.equal(c_other, c)
        # the replayed mapping output's graph reaches the style encoder's weights
        w = model.domains["I"].style_encoder.head.weight
        (grad,) = torch.autograd.grad(codes["R"].sum(), w)
        assert grad.abs().sum() > 0
    assert not any("forward" in vars(m) for m in model.modules())


def test_generator_parts_excludes_the_discriminators():
    model = liet.create_model("iid_li", **TINY_MODEL)
    parts = generator_parts(model)
    assert {"I.content_encoder", "R.generator", "f_I", "merger", "densifier"} <= set(parts)
    disc = {id(m) for m in model.discriminators.modules()}
    assert not any(id(m) in disc for m in parts.values())
    assert generator_parts(nn.Linear(2, 2)) == {}
