"""The agent's configuration: one dataclass (model + training), saved inside every checkpoint.

Presets live in ``PRESETS``; a YAML/JSON file or keyword overrides refine a preset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from syfis.data.datadir import DATASETS
from syfis.errors import DataError
from syfis.io.configfile import check_budget, load_preset_config
from syfis.text.config import TextConfig


@dataclass(frozen=True)
class AgentConfig(TextConfig):
    KIND: ClassVar[str] = "agent"

    # model: Recurrent VLN-BERT (PREVALENT: BERT-base, 9 language layers (TextConfig), 4 cross-modal layers)
    vl_layers: int = 4
    critic_dropout: float = 0.5  # Recurrent VLN-BERT's --dropout, used in its critic
    feat_dropout: float = 0.4  # on the visual part of the candidate features
    angle_dim: int = 128
    max_instr_len: int = 80  # tokens including [CLS] and [SEP]
    # translator in the loop (paper §3.4): text input [X; X~'; X'']
    use_translator: bool = True
    freeze_translator: bool = False  # keep the pre-trained translator fixed (VLN-Trans-R2R: also β2 = β3 = 0)
    # a departure from the paper (docs/agent.md, "SS"): the split head reads [X~'_i; the agent's state]
    # instead of X~'_i alone — X~' says nothing of how far along its path the agent is, the state does
    split_reads_state: bool = True
    # the split head's learning rate is lr x this: it starts fresh in fine-tuning and gets one update per
    # iteration, far fewer than it needs to leave the prior within a short run (docs/agent.md, "SS")
    split_lr_scale: float = 1.0
    # navigation; ``dataset`` picks the episode files (DataDir.episodes_file) and the defaults below
    dataset: str = "r2r"
    max_actions: int = 15
    # training (paper: IL + A2C, lambda = 0.2, beta2 = 1 (SIG), beta3 = 0.1 (SS); AdamW lr 1e-5, batch 16)
    il_weight: float = 0.2  # lambda of L_nav = lambda * L_IL + L_RL
    # "batch": IL summed over steps and divided by the batch size (Recurrent VLN-BERT, the authors);
    # "steps": mean over live steps (= "batch" / mean live steps per episode, ~6 on R2R: λ 0.2 there
    # is λ ≈ 1.2 here)
    il_norm: str = "batch"
    rl_weight: float = 1.0  # 0 = imitation only
    sig_weight: float = 1.0  # beta2
    ss_weight: float = 0.1  # beta3
    gamma: float = 0.9
    entropy_weight: float = 0.01
    # Recurrent VLN-BERT's critic loss is 0.5·(R − V)²: the rollout's ½ squared error × 1
    critic_weight: float = 1.0
    lr: float = 1e-5
    # "constant" (Recurrent VLN-BERT) or "linear": lr · (1 − i / iters) at iteration i (a run's last
    # steps barely move, so its final checkpoint is not one noisy step away from a better one)
    lr_schedule: str = "constant"
    # Recurrent VLN-BERT builds torch.optim.AdamW(params, lr=args.lr): torch's default decay 0.01
    weight_decay: float = 0.01
    batch_size: int = 16
    iters: int = 300000
    grad_clip: float = 40.0  # max norm of the navigator's gradient (train.clipped_parameters)
    seed: int = 0
    blank_instructions: bool = False  # the ablation: every instruction replaced by an empty one
    log_every: int = 50
    eval_every: int = 2000
    checkpoint_every: int = 2000
    eval_max_episodes: int = 0  # 0 = the whole validation split
    # also write each evaluation's trajectories (predictions/{split}_{iter}.json, the submission format):
    # per-episode scores of every evaluation, e.g. for a bootstrap over paths (the ablation)
    eval_predictions: bool = False

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> AgentConfig:
        if "split_reads_state" not in data and data.get("use_translator", True):
            # configs saved before the option describe split heads that read X~' alone
            data = {**data, "split_reads_state": False}
        return super().from_dict(data, source)

    def __post_init__(self) -> None:
        if self.dataset not in DATASETS:
            raise ValueError(f"dataset must be one of {', '.join(DATASETS)}, got {self.dataset!r}")
        super().__post_init__()
        if self.lr_schedule not in ("constant", "linear"):
            raise ValueError(f"lr_schedule must be 'constant' or 'linear', not {self.lr_schedule!r}")
        if self.il_norm not in ("batch", "steps"):
            raise ValueError(f"il_norm must be 'batch' or 'steps', not {self.il_norm!r}")
        for name in ("hidden", "heads", "batch_size", "max_actions", "max_instr_len"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")
        check_budget("iters", self.iters, "--iters")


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
        critic_dropout=0.1,
        feat_dropout=0.2,
        # 1e-3 decayed linearly to 0: the quick run's final checkpoint reads the instructions (issue 18;
        # benchmarks/results/agent_quick_run.json); constant 5e-4 left it 5-9 SR points lower
        lr=1e-3,
        lr_schedule="linear",
        weight_decay=0.0,
        batch_size=16,
        iters=300,
        il_weight=0.2,  # with il_norm "batch" as in the paper: the paper's balance of IL vs SIG / SS
        rl_weight=0.0,
        # SS as measured to learn in a CPU-length run (docs/agent.md, "SS"): β3 = 1 and the fresh split
        # head at 10 x lr; at the paper's 0.1 and 1 x it ends the recipe at its prior (issue 26)
        ss_weight=1.0,
        split_lr_scale=10.0,
        log_every=20,
        eval_every=100,
        checkpoint_every=100,
    ),
}


# What a benchmark changes in any preset (a config file or an explicit override still wins).
DATASET_DEFAULTS: dict[str, dict[str, object]] = {
    "r2r": {},
    # R4R paths are about twice as long (12 vs 6 steps) and so are the joined instructions: HAMT's R4R
    # fine-tuning (VLN-HAMT finetune_src/scripts/run_r4r.sh) uses maxAction 30 and maxInput 100
    "r4r": {"max_actions": 30, "max_instr_len": 100},
    # one sentence is one sub-instruction: the paper drops SS on R2R-Last (VLN-Trans §4.5)
    "r2r-last": {"ss_weight": 0.0},
}


def load_config(preset: str = "small", path: str | Path | None = None, dataset: str | None = None,
                **overrides) -> AgentConfig:
    """A preset with the ``dataset``'s defaults, refined by a YAML/JSON file, refined by keyword overrides
    (None values ignored). Without ``dataset``, a file's ``dataset`` key (else r2r) picks the defaults."""
    presets = PRESETS
    if preset in PRESETS:
        if dataset is None and path is not None:
            from syfis.io.configfile import read_config_file

            dataset = read_config_file(path).get("dataset")
        dataset = dataset or "r2r"
        if dataset not in DATASET_DEFAULTS:
            raise DataError("--dataset", str(dataset), "unknown dataset",
                            f"choose one of {', '.join(DATASETS)}")
        presets = {preset: PRESETS[preset].override(dataset=dataset, **DATASET_DEFAULTS[dataset])}
    return load_preset_config(presets, preset, path, **overrides)
