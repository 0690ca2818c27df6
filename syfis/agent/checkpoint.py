"""One-file agent checkpoints, loading PREVALENT / Recurrent-VLN-BERT weights, and the translator.

A checkpoint holds the config, the tokenizer (vocabulary + digest), the feature setup, the translator's
config and vocabulary (its weights are part of the agent's), model + optimizer state, the iteration,
data position and RNG states; it is written to a temporary name and renamed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.errors import DataError
from syfis.runtime.checkpointing import (
    load_checkpoint_file,
    load_state_checked,
    read_weights,
    save_checkpoint_file,
    state_digest,
    training_state,
)
from syfis.text.pretrained import (
    AGENT_FORMAT,
    PRETRAINED_HINT,
    is_agent_checkpoint,
    map_pretrained_keys,
    unwrap_state_dict,
)
from syfis.text.tokenizer import AgentTokenizer, tokenizer_from_dict

FORMAT = AGENT_FORMAT
VERSION = 1
ENCODER_PREFIX = "text_encoder."  # a states-mode translator's frozen encoder, in its state dict
BRANCH_PREFIX = "vln_bert."  # the same tensors in the agent
BRANCH_PREFIXES = (BRANCH_PREFIX + "embeddings.", BRANCH_PREFIX + "lalayer.")


@dataclass
class TranslatorInfo:
    """What the agent needs to rebuild its translator: config, vocabulary, and where it came from."""

    config: dict
    vocab: list[str]
    feature_dim: int
    source: str
    text_dim: int | None = None  # the size of the token states its text LSTM reads (the agent's hidden)
    tokenizer_digest: str = ""  # the tokenizer of its pre-training text encoder = its generation vocabulary
    encoder_digest: str = ""  # the weights of that text encoder (syfis.runtime.checkpointing.state_digest)
    encoder_source: str = ""  # where they came from (its --text-encoder)

    def build(self):
        from syfis.translator.config import TranslatorConfig
        from syfis.translator.model import Translator, TranslatorShape

        cfg = TranslatorConfig.from_dict(self.config, source=f"translator config of {self.source}")
        shape = TranslatorShape(len(self.vocab), self.feature_dim, self.text_dim)
        return Translator(cfg, shape)

    def to_dict(self) -> dict:
        return {
            "config": self.config,
            "vocab": self.vocab,
            "feature_dim": self.feature_dim,
            "source": self.source,
            "text_dim": self.text_dim,
            "tokenizer_digest": self.tokenizer_digest,
            "encoder_digest": self.encoder_digest,
            "encoder_source": self.encoder_source,
        }


def load_pretrained_translator(path: str | Path) -> tuple[torch.nn.Module, TranslatorInfo, AgentTokenizer]:
    """The pre-trained translator of a ``syfis train-translator --text-encoder`` checkpoint (weights
    loaded, without its frozen text encoder: inside the agent it reads the agent's X) and the tokenizer
    of that encoder, which the agent must use."""
    from syfis.translator.checkpoint import load_checkpoint as load_translator_checkpoint
    from syfis.translator.checkpoint import load_translator

    ckpt = load_translator_checkpoint(path)
    if not ckpt.get("text_encoder"):
        raise DataError(
            path,
            "text_encoder",
            "this translator was pre-trained on its own word vocabulary, which cannot spell many "
            "instruction words (about 24 % of R2R's are unknown to it), so the agent cannot use it",
            "pre-train it on the agent's token states: `syfis train-translator --text-encoder "
            "BASELINE_AGENT/latest.pt` (or PREVALENT's pytorch_model.bin with --vocab vocab.txt)",
        )
    model, _, ckpt = load_translator(path, with_text_encoder=False)
    model.train()
    enc = ckpt["text_encoder"]
    tokenizer = tokenizer_from_dict(enc["tokenizer"])
    # the frozen encoder's own tensors are in the checkpoint: its identity is computed from them (the
    # recorded digest must agree; checkpoints from before it was recorded get it all the same)
    digest = state_digest({k[len(ENCODER_PREFIX):]: v for k, v in ckpt["model"].items()
                           if k.startswith(ENCODER_PREFIX)})
    if enc.get("digest", digest) != digest:
        raise DataError(path, "text_encoder", "the text encoder tensors do not match the digest recorded "
                        "when it was pre-trained", "the file was altered; pre-train the translator again")
    info = TranslatorInfo(dict(ckpt["config"]), list(ckpt["vocab"]), int(ckpt["features"]["dim"]), str(path),
                          int(enc["config"]["hidden"]), tokenizer.digest(), digest,
                          str(enc.get("source", "")))
    return model, info, tokenizer


def language_branch_digest(agent: NavigationAgent) -> str:
    """The digest of the agent's language branch (embeddings + language layers): what a translator's
    text encoder is a frozen copy of, named as the encoder names its tensors."""
    return state_digest({k[len(BRANCH_PREFIX):]: v for k, v in agent.state_dict().items()
                         if k.startswith(BRANCH_PREFIXES)})


def check_language_branch(agent: NavigationAgent, info: TranslatorInfo, pretrained: Path | None,
                          allow: bool, warn) -> None:
    """A translator pre-trained on one language branch, given to an agent that starts from another, reads
    token states it never saw (docs/agent.md's recipe: --pretrained the --text-encoder it was trained on).
    Refused, or with ``allow`` reported through ``warn``."""
    if not info.encoder_digest:  # a checkpoint made before train-agent could know
        return
    own = language_branch_digest(agent)
    if own == info.encoder_digest:
        return
    start = f"--pretrained {pretrained}" if pretrained is not None else "fresh weights (no --pretrained)"
    source = info.encoder_source
    branch = f"the language branch of {source}" if source else "a language branch"
    reason = (f"the translator was pre-trained on {branch} ({info.encoder_digest}), but this agent starts "
              f"from {start} ({own}): the translator would read token states it never saw")
    if allow:
        warn(f"{info.source}: {reason} (--allow-encoder-mismatch)")
        return
    raise DataError(info.source, "text_encoder", reason,
                    f"pass --pretrained {source or 'WEIGHTS'} (the --text-encoder it was pre-trained with), "
                    "or --allow-encoder-mismatch to train anyway")


def save_checkpoint(
    path: str | Path,
    *,
    model: NavigationAgent,
    optimizer: torch.optim.Optimizer | None,
    tokenizer: AgentTokenizer,
    iteration: int,
    features: dict,
    translator: TranslatorInfo | None,
    rng: list[dict] | None = None,
    extra: dict | None = None,
) -> Path:
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "tokenizer": tokenizer.to_dict(),
        "features": dict(features),
        "translator": translator.to_dict() if translator is not None else None,
        "iteration": int(iteration),
        **training_state(model, optimizer, rng, extra),
    }
    return save_checkpoint_file(path, ckpt)


def load_checkpoint(path: str | Path) -> dict:
    return load_checkpoint_file(path, FORMAT, "agent", "train one with `syfis train-agent`")


def build_agent(
    ckpt: dict, source: str = "checkpoint"
) -> tuple[NavigationAgent, AgentTokenizer, TranslatorInfo | None]:
    """The agent of a checkpoint dict (weights loaded, shapes checked tensor by tensor)."""
    config = AgentConfig.from_dict(ckpt["config"], source=f"{source} config")
    tokenizer = tokenizer_from_dict(ckpt["tokenizer"])
    info = TranslatorInfo(**ckpt["translator"]) if ckpt.get("translator") else None
    translator = info.build() if info is not None else None
    model = NavigationAgent(
        config, len(tokenizer), int(ckpt["features"]["dim"]) + config.angle_dim, translator
    )
    load_state_checked(model, ckpt["model"], source, strict=True)
    return model, tokenizer, info


def load_pretrained_weights(
    model: NavigationAgent,
    path: str | Path,
    tokenizer: AgentTokenizer,
    strict: bool = False,
    report=print,
    raw: dict | None = None,
) -> tuple[list[str], list[str]]:
    """Initialise from PREVALENT / Recurrent-VLN-BERT weights, or from a ``syfis train-agent``
    checkpoint (the sample world's baseline agent, whose language branch the translator was pre-trained
    on). Returns (fresh keys, ignored keys); every tensor left fresh is reported (one line each through
    ``report``). With ``strict``, a backbone (``vln_bert.*``) tensor left fresh is an error.

    The word embeddings must have one row per token of ``tokenizer``. ``raw``: the file as
    ``read_weights`` returned it, when the caller has already read it (a PREVALENT file is ~0.5 GB).
    """
    path = Path(path)
    if raw is None:
        raw = read_weights(path, PRETRAINED_HINT, "pretrained weights")
    if is_agent_checkpoint(raw):
        if raw["tokenizer"]["digest"] != tokenizer.digest():
            raise DataError(path, "tokenizer", "the agent checkpoint's vocabulary differs from this run's",
                            "use the checkpoint's tokenizer (train-agent does so for --pretrained CKPT)")
        state = dict(raw["model"])
    else:
        state = map_pretrained_keys(unwrap_state_dict(raw, path))
    emb = state.get("vln_bert.embeddings.word_embeddings.weight")
    if emb is not None and emb.shape[0] != len(tokenizer):
        raise DataError(
            path,
            "vln_bert.embeddings.word_embeddings.weight",
            f"the weights have {emb.shape[0]} token embeddings but the vocabulary has "
            f"{len(tokenizer)} tokens",
            "use the vocab.txt that belongs to these weights",
        )
    # the translator comes from its own pre-training checkpoint, never from backbone weights
    state = {k: v for k, v in state.items() if not k.startswith("translator.")}
    fresh, ignored = load_state_checked(model, state, str(path), strict=False)
    fresh = [k for k in fresh if not k.startswith("translator.")]
    for key in fresh:
        report(f"{path.name}: {key} left at its initialisation")
    for key in ignored:
        report(f"{path.name}: {key} not used by the agent")
    backbone = [k for k in fresh if k.startswith("vln_bert.")]
    if strict and backbone:
        raise DataError(
            path,
            backbone[0],
            f"{len(backbone)} backbone tensor(s) are not in the weights and would stay fresh "
            f"(e.g. {', '.join(backbone[:3])})",
            "pass weights of this architecture (same layer counts and names), or drop --strict-pretrained",
        )
    return fresh, ignored
