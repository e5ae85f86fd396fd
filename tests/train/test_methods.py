"""The method registry: a fourth method is one registration of a model and an objective."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
import torch

import liet
from liet.losses import AdversarialLoss, ImageReconstructionLoss, PhysicalLoss
from liet.models import MODELS, Architecture, IntrinsicModel, register_architecture
from liet.train import METHODS, Method, get_method, list_methods, main, register_method
from liet.train.config import ConfigError
from liet.train.logging import read_log
from liet.train.objectives import Objective, USI3DLossConfig, USI3DObjective
from tests.train._helpers import tiny_overrides

TOY_ARCH = Architecture(domains={"I": 3, "R": 3, "S": 3}, mappings={"I": ("R", "S")},
                        discriminators=("R", "S"))


@dataclass
class ToyLossConfig:
    """Weights of the toy objective."""

    adv: float = 1.0
    img: float = 10.0
    phy: float = 1.0

    def weights(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in ToyObjective.GENERATOR_TERMS}


class ToyObjective(Objective):
    """Image -> albedo / shade with an adversarial, a reconstruction and a physical term."""

    GENERATOR_TERMS = ("adv", "img", "phy")

    def __init__(self, cfg: ToyLossConfig) -> None:
        super().__init__(cfg.weights())
        self.gan, self.img_loss, self.phy_loss = AdversarialLoss(), ImageReconstructionLoss(), PhysicalLoss()

    def _translate(self, model: IntrinsicModel, batch):
        c, p = model.encode("I", model.prepare_image(batch["image"]))
        codes = model.map_style("I", p)
        return c, p, model.decode("R", c, codes["R"]), model.decode("S", c, codes["S"])

    def discriminator_terms(self, model, batch):
        with torch.no_grad():
            _, _, x_ri, x_si = self._translate(model, batch)
        adv = self.gan.discriminator(model.discriminate("R", x_ri),
                                     model.discriminate("R", model.to_network(batch["domain_albedo"])))
        adv = adv + self.gan.discriminator(model.discriminate("S", x_si),
                                           model.discriminate("S", model.to_network(batch["domain_shade"])))
        return {"adv": adv}

    def generator_terms(self, model, batch):
        c, p, x_ri, x_si = self._translate(model, batch)
        to01 = model.from_network
        terms = {}
        if self.active("adv"):
            terms["adv"] = (self.gan.generator(model.discriminate("R", x_ri))
                            + self.gan.generator(model.discriminate("S", x_si)))
        if self.active("img"):
            terms["img"] = self.img_loss(to01(model.decode("I", c, p)), batch["image"])
        if self.active("phy"):
            terms["phy"] = self.phy_loss(batch["image"], to01(x_ri), to01(x_si))
        return terms

    @torch.no_grad()
    def visuals(self, model, batch):
        _, _, x_ri, x_si = self._translate(model, batch)
        return ({"input": batch["image"], "albedo": model.from_network(x_ri),
                 "shade": model.from_network(x_si)}, {})


@pytest.fixture
def toy_method():
    register_architecture("_toy_rs", TOY_ARCH, "Toy: image -> albedo / shade, no merger.")
    method = register_method(Method(
        name="_toy", model="_toy_rs", loss=ToyLossConfig, objective=ToyObjective,
        description="Train the toy method.", examples=("loss.phy=0", "model.dim=8")))
    yield method
    METHODS._builders.pop("_toy")
    MODELS._builders.pop("_toy_rs")
    MODELS._options.pop("_toy_rs")


def test_a_toy_method_trains_through_the_one_registration(toy_method, tiny_data, tmp_path, capsys):
    assert "_toy" in list_methods() and get_method("_toy") is toy_method
    run_dir = tmp_path / "run"
    assert main("_toy", tiny_overrides(tiny_data, run_dir, 2, image_every=2)) == 0
    records = read_log(run_dir / "log.jsonl")
    assert [r["step"] for r in records] == [1, 2]
    for r in records:
        for key in ("g/adv", "g/img", "g/phy", "g/total", "d/adv", "d/total"):
            assert math.isfinite(r[key]), key
    assert (run_dir / "images/step_0000002.png").is_file()
    model = liet.load_model(run_dir / "checkpoints/model.safetensors")
    assert isinstance(model, IntrinsicModel) and model.merger is None and model.config["dim"] == 8
    # its config is typed by its model and its loss switches work like the built-in ones'
    capsys.readouterr()
    assert main("_toy", ["model.stlye_dim=8"]) == 2
    assert "python -m liet.train _toy: error: unknown config key 'model.stlye_dim'" in capsys.readouterr().err
    cfg = toy_method.load_config(overrides=["loss.phy=0"])
    assert toy_method.make_objective(cfg.loss).generator_term_names == ("adv", "img")
    # resuming continues it
    assert main("_toy", tiny_overrides(tiny_data, run_dir, 3, resume="auto")) == 0
    assert [r["step"] for r in read_log(run_dir / "log.jsonl")] == [1, 2, 3]


def test_register_method_checks_what_it_is_given():
    with pytest.raises(ValueError, match="method 'usi3d' is already registered"):
        register_method(get_method("usi3d"))
    with pytest.raises(KeyError, match="unknown model 'nosuch'"):
        register_method(Method("x", "nosuch", USI3DLossConfig, USI3DObjective, "x"))
    with pytest.raises(TypeError, match="'retinex' has no config hook"):
        register_method(Method("x", "retinex", USI3DLossConfig, USI3DObjective, "x"))
    with pytest.raises(TypeError, match="loss must be a dataclass with weights"):
        register_method(Method("x", "usi3d", dict, USI3DObjective, "x"))
    assert "x" not in list_methods()
    with pytest.raises(KeyError, match="unknown method 'nosuch'; valid names: iid_li, liet, usi3d"):
        get_method("nosuch")
    with pytest.raises(KeyError, match="no 'huge' preset; presets: paper, quick"):
        get_method("liet").preset_path("huge")


def test_resume_files_of_older_versions_still_resume(tiny_data, tmp_path):
    """A resume file written before the model config named its densifier slot."""
    run_dir = tmp_path / "run"
    assert main("usi3d", tiny_overrides(tiny_data, run_dir, 1)) == 0
    path = run_dir / "checkpoints/resume.pt"
    state = torch.load(path, weights_only=True)
    del state["model_config"]["densifier"]
    del state["train_seconds"]  # ... and before the recipes kept their training clock
    torch.save(state, path)
    assert main("usi3d", tiny_overrides(tiny_data, run_dir, 2, resume="auto")) == 0
    assert [r["step"] for r in read_log(run_dir / "log.jsonl")] == [1, 2]
    state = torch.load(path, weights_only=True)
    # the first session's time is unknown: the clock stays unknown instead of restarting at 0
    assert state["train_seconds"] is None and "time/train_s" not in read_log(run_dir / "log.jsonl")[-1]
    state["model_config"]["dim"] = 16  # another model config is refused, naming both
    torch.save(state, path)
    cfg = get_method("usi3d").load_config(overrides=tiny_overrides(tiny_data, run_dir, 3, resume="auto"))
    from liet.train import GANTrainer

    with pytest.raises(ConfigError, match="resume: .*differs from this run's"):
        GANTrainer(cfg, get_method("usi3d")).setup()
