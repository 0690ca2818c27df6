"""Evaluate an agent checkpoint on a split: greedy trajectories -> submission file -> metrics."""

from __future__ import annotations

from pathlib import Path

import torch

from syfis.agent.checkpoint import build_agent, load_checkpoint
from syfis.agent.rollout import EpisodeEncoder
from syfis.agent.train import default_features, evaluate, load_split
from syfis.atomicfile import write_text_atomic
from syfis.datadir import DataDir
from syfis.env import NavEnv, SkipReport
from syfis.errors import DataError
from syfis.features import open_features
from syfis.jsonio import dumps_finite


def write_predictions(path: str | Path, predictions: list[dict]) -> Path:
    """The standard submission file, written to a temporary name and renamed."""
    return write_text_atomic(dumps_finite(predictions), path)


def evaluate_checkpoint(
    ckpt_path: str | Path,
    data_dir: str | Path,
    split: str,
    features: str | Path | None = None,
    batch_size: int = 32,
    blank_instructions: bool | None = None,
) -> tuple[dict[str, float], list[dict], SkipReport]:
    """Metrics and predictions of a checkpoint on ``split`` (episodes without features are counted skips)."""
    ckpt = load_checkpoint(ckpt_path)
    agent, tokenizer, _ = build_agent(ckpt, str(ckpt_path))
    agent.eval()
    data = DataDir.open(data_dir)
    feature_path = Path(features) if features else default_features(data)
    store = open_features(feature_path)
    if store.dim != ckpt["features"]["dim"]:
        raise DataError(
            feature_path,
            "",
            f"features are {store.dim}-dimensional but {ckpt_path} was trained on {ckpt['features']['dim']}",
            "use the feature file the agent was trained with",
        )
    graphs = data.graphs()
    skips = SkipReport()
    episodes = load_split(data, split, store, skips, graphs)
    if not episodes:
        raise DataError(data.r2r_file(split), "", f"no episode of {split} can be navigated: {skips.lines()}")
    blank = agent.config.blank_instructions if blank_instructions is None else blank_instructions
    encoder = EpisodeEncoder(tokenizer, agent.config.max_instr_len, blank)
    env = NavEnv(graphs, store, agent.config.max_actions)
    with torch.no_grad():
        metrics, preds = evaluate(agent, episodes, env, encoder, batch_size, torch.device("cpu"))
    return metrics, preds, skips
