"""The text model's sizes: the part of a config the BERT layers and the frozen text encoder need.

The agent's config extends it (``syfis.agent.config.AgentConfig``); a translator checkpoint records it
for its text encoder. The defaults are BERT-base as PREVALENT uses it (9 language layers).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar

from syfis.io.configfile import DataclassConfig


@dataclass(frozen=True)
class TextConfig(DataclassConfig):
    KIND: ClassVar[str] = "text model"

    hidden: int = 768
    heads: int = 12
    intermediate: int = 3072
    la_layers: int = 9  # BERT layers of the language branch (PREVALENT's ``lalayer``)
    max_positions: int = 512
    type_vocab: int = 2
    dropout: float = 0.1  # BERT layers (PREVALENT's hidden_dropout_prob)
    layer_norm_eps: float = 1e-12

    def __post_init__(self) -> None:
        if self.hidden % self.heads:
            raise ValueError(f"hidden ({self.hidden}) must be a multiple of heads ({self.heads})")

    @classmethod
    def part_of(cls, data: dict, source: str = "config") -> TextConfig:
        """The text-model part of a larger config dict (an agent's config); its other keys are ignored."""
        names = {f.name for f in fields(TextConfig)}
        return TextConfig.from_dict({k: v for k, v in data.items() if k in names}, source)
