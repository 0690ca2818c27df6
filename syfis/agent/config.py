"""The agent's configuration: one dataclass (model + training), saved inside every checkpoint.

Presets live in ``PRESETS``; a YAML/JSON file or keyword overrides refine a preset.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from syfis.errors import DataError


@dataclass(frozen=True)
class AgentConfig:
    # model: Recurrent VLN-BERT (PREVALENT: BERT-base, 9 language layers, 4 cross-modal layers)
    hidden: int = 768
    heads: int = 12
    intermediate: int = 3072
    la_layers: int = 9
    vl_layers: int = 4
    max_positions: int = 512
    type_vocab: int = 2
    dropout: float = 0.1
    feat_dropout: float = 0.4  # on the visual part of the candidate features
    layer_norm_eps: float = 1e-12
    angle_dim: int = 128
    max_instr_len: int = 80  # tokens including [CLS] and [SEP]
    # translator in the loop (paper §3.4): text input [X; X~'; X'']
    use_translator: bool = True
    # navigation
    max_actions: int = 15
    # training (paper: IL + A2C, lambda = 0.2, beta2 = 1 (SIG), beta3 = 0.1 (SS); AdamW lr 1e-5, batch 16)
    il_weight: float = 0.2  # lambda of L_nav = lambda * L_IL + L_RL
    rl_weight: float = 1.0  # 0 = imitation only
    sig_weight: float = 1.0  # beta2
    ss_weight: float = 0.1  # beta3
    gamma: float = 0.9
    entropy_weight: float = 0.01
    critic_weight: float = 0.5
    lr: float = 1e-5
    weight_decay: float = 0.0
    batch_size: int = 16
    iters: int = 300000
    grad_clip: float = 40.0
    seed: int = 0
    blank_instructions: bool = False  # the ablation: every instruction replaced by an empty one
    log_every: int = 50
    eval_every: int = 2000
    checkpoint_every: int = 2000
    eval_max_episodes: int = 0  # 0 = the whole validation split

    def __post_init__(self) -> None:
        if self.hidden % self.heads:
            raise ValueError(f"hidden ({self.hidden}) must be a multiple of heads ({self.heads})")
        for name in ("hidden", "heads", "batch_size", "max_actions", "max_instr_len"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> AgentConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DataError(
                source,
                "",
                f"unknown agent config keys: {', '.join(unknown)}",
                f"known keys: {', '.join(sorted(known))}",
            )
        try:
            return cls(**data)
        except (TypeError, ValueError) as e:
            raise DataError(source, "", f"invalid agent config: {e}") from None

    def override(self, **changes) -> AgentConfig:
        changes = {k: v for k, v in changes.items() if v is not None}
        try:
            return replace(self, **changes)
        except (TypeError, ValueError) as e:
            raise DataError("config", "", f"invalid agent config: {e}") from None


PRESETS: dict[str, AgentConfig] = {
    # the paper's size: loads PREVALENT / Recurrent-VLN-BERT weights (with a BERT vocab.txt)
    "paper": AgentConfig(),
    # trains in minutes on a CPU: tests, demos, the sample world (hidden matches the small translator).
    # Imitation only: from random weights A2C needs far more iterations than a CPU demo has, and its early
    # noise drowns the teacher at λ = 0.2; set il_weight / rl_weight back for long runs.
    "small": AgentConfig(
        hidden=128,
        heads=4,
        intermediate=256,
        la_layers=2,
        vl_layers=2,
        max_positions=128,
        dropout=0.1,
        feat_dropout=0.2,
        lr=5e-4,
        batch_size=16,
        iters=300,
        il_weight=1.0,
        rl_weight=0.0,
        log_every=20,
        eval_every=100,
        checkpoint_every=100,
    ),
}


def load_config(preset: str = "small", path: str | Path | None = None, **overrides) -> AgentConfig:
    """A preset, refined by a YAML/JSON file, refined by keyword overrides (None values ignored)."""
    if preset not in PRESETS:
        raise DataError("--preset", preset, "unknown preset", f"choose one of {', '.join(PRESETS)}")
    config = PRESETS[preset]
    if path is not None:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise DataError(path, "", f"cannot read config: {e}") from None
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text) or {}
        if not isinstance(data, dict):
            raise DataError(path, "", "a config file must hold a mapping of config keys to values")
        config = AgentConfig.from_dict({**config.to_dict(), **data}, source=str(path))
    return config.override(**overrides)
