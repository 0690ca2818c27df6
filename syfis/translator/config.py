"""The translator's configuration: one dataclass, saved inside every checkpoint.

Presets live in a registry (``PRESETS``); a YAML/JSON config file or keyword overrides refine a preset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from syfis.io.configfile import DataclassConfig, check_budget, load_preset_config

GENERATOR_INPUTS = ("attended", "attended+text")


@dataclass(frozen=True)
class TranslatorConfig(DataclassConfig):
    KIND: ClassVar[str] = "translator"

    # model
    hidden: int = 768
    embed: int = 300
    dropout: float = 0.1
    # None: every value the feature file holds; an int keeps the first ``feature_dim`` (HAMT/DUET slicing)
    feature_dim: int | None = None
    angle_dim: int = 128
    # LayerNorm over each view's visual feature before the view LSTM: features come at any scale
    # (ResNet pool5 ~1, CLIP unit-norm, the sample world ~0.05) and would otherwise be swamped by the angles
    visual_norm: bool = True
    # "attended" is the paper's X' = softmax(MLP(X~')); "attended+text" also feeds X~ to the MLP
    generator_input: str = "attended"
    # X~'_i = tanh(W_o [ctx_i; x~_i]) (the authors' Speaker attention); false: X~'_i = ctx_i (the paper's
    # equation read literally: no text state in X~', so SS cannot learn; docs/agent.md)
    speaker_attention: bool = True
    blind_vision: bool = False  # zero the visual features (angle features kept): the language-only baseline
    # losses (paper §3.3)
    alpha_sig: float = 1.0
    alpha_dsl: float = 1.0
    margin: float = 1.0
    # DSL positives must hold a distinctive landmark (paper §3.3); ``fallback`` rows serve SIG only
    dsl_fallback: bool = False
    # optimisation (paper: AdamW, lr 1e-5, batch 16)
    lr: float = 1e-5
    weight_decay: float = 0.01
    batch_size: int = 16
    steps: int = 20000
    grad_clip: float = 0.0  # 0 = off
    # data
    max_len: int = 32
    num_workers: int = 0
    seed: int = 0
    # schedule
    log_every: int = 20
    eval_every: int = 1000
    checkpoint_every: int = 1000
    eval_max_examples: int = 2000  # 0 = the whole validation split

    def __post_init__(self) -> None:
        if self.generator_input not in GENERATOR_INPUTS:
            raise ValueError(f"generator_input must be one of {GENERATOR_INPUTS}, "
                             f"not {self.generator_input!r}")
        for name in ("hidden", "embed", "batch_size", "max_len"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")
        check_budget("steps", self.steps, "--steps")

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> TranslatorConfig:
        if "visual_norm" not in data:
            # configs saved before visual_norm existed describe models without that LayerNorm
            data = {**data, "visual_norm": False}
        if "speaker_attention" not in data:
            # and those saved before speaker_attention existed, models whose X~' is the bare context
            data = {**data, "speaker_attention": False}
        return super().from_dict(data, source)


PRESETS: dict[str, TranslatorConfig] = {
    # the paper's values
    "paper": TranslatorConfig(),
    # a model that trains in minutes on a CPU: for tests, demos and the sample world
    # (its generator also reads X~: a small model learns language much faster so; docs/translator.md)
    "small": TranslatorConfig(hidden=128, embed=64, dropout=0.1, lr=2e-3, steps=3000, eval_every=250,
                              checkpoint_every=250, log_every=10, eval_max_examples=1000,
                              generator_input="attended+text"),
}


def load_config(preset: str = "paper", path: str | Path | None = None, **overrides) -> TranslatorConfig:
    """A preset, refined by a YAML/JSON file, refined by keyword overrides (None values ignored)."""
    return load_preset_config(PRESETS, preset, path, **overrides)
