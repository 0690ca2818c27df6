"""Evaluate an agent on a split: greedy trajectories -> submission file -> metrics.

Stands on its own: training imports these functions (``evaluate``, ``predict``, ``load_split``,
``default_features``), never the reverse.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from syfis.agent.checkpoint import build_agent, load_checkpoint
from syfis.agent.model import NavigationAgent
from syfis.agent.rollout import EpisodeEncoder, greedy_rollout
from syfis.data.datadir import DataDir
from syfis.errors import DataError
from syfis.features.stores import open_features
from syfis.io.atomicfile import write_text_atomic
from syfis.io.jsonio import dumps_finite
from syfis.navigation.env import NavEnv
from syfis.navigation.episodes import NavEpisode, SkipReport, load_split
from syfis.navigation.metrics import score_trajectory, summarize
from syfis.runtime.devices import resolve_device


def default_features(data: DataDir) -> Path:
    found = sorted(data.features_dir.glob("*.h5")) + sorted(data.features_dir.glob("*.tsv"))
    if not found:
        raise DataError(
            data.features_dir, "", "no feature file (*.h5 or *.tsv) in the data dir", "pass --features FILE"
        )
    return found[0]


def predict(
    agent: NavigationAgent,
    episodes: list[NavEpisode],
    env: NavEnv,
    encoder: EpisodeEncoder,
    batch_size: int,
    device: torch.device,
    on_batch: Callable[[int], None] | None = None,
) -> list[dict]:
    """Greedy trajectories of every episode, as submission records."""
    was_training = agent.training
    agent.eval()
    out = []
    for start in range(0, len(episodes), batch_size):
        out.extend(greedy_rollout(agent, env, episodes[start : start + batch_size], encoder, device))
        if on_batch:
            on_batch(min(batch_size, len(episodes) - start))
    agent.train(was_training)
    return out


def evaluate(
    agent: NavigationAgent,
    episodes: list[NavEpisode],
    env: NavEnv,
    encoder: EpisodeEncoder,
    batch_size: int,
    device: torch.device,
) -> tuple[dict[str, float], list[dict]]:
    """Greedy predictions and their mean metrics (each instruction scored against its own path)."""
    preds = predict(agent, episodes, env, encoder, batch_size, device)
    scores = [
        score_trajectory(env.graphs[ep.scan], ep.path, [s[0] for s in p["trajectory"]], ep.instr_id)
        for p, ep in zip(preds, episodes, strict=True)
    ]
    return summarize(scores), preds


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
    dataset: str | None = None,
    episodes_file: str | Path | None = None,
    device: str = "auto",
    max_episodes: int = 0,
) -> tuple[dict[str, float], list[dict], SkipReport]:
    """Metrics and predictions of a checkpoint on ``split`` of ``dataset`` (default: the one it was trained
    on), or on ``episodes_file``; episodes without features are counted skips. ``device`` is a
    ``--device`` value (syfis.runtime.devices); ``max_episodes`` > 0 keeps the first that many navigable
    instructions, in file order."""
    torch_device = resolve_device(device)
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
    dataset = dataset or agent.config.dataset
    file = Path(episodes_file) if episodes_file is not None else data.episodes_file(dataset, split)
    episodes = load_split(data, split, store, skips, graphs, dataset, file)
    if not episodes:
        raise DataError(file, "", f"no episode of {split} can be navigated: {'; '.join(skips.lines())}")
    if max_episodes > 0:
        episodes = episodes[:max_episodes]
    blank = agent.config.blank_instructions if blank_instructions is None else blank_instructions
    encoder = EpisodeEncoder(tokenizer, agent.config.max_instr_len, blank)
    # the action budget is the benchmark's (R4R: 30), not necessarily the one the agent was trained with
    max_actions = agent.config.max_actions
    if dataset != agent.config.dataset:
        from syfis.agent.config import DATASET_DEFAULTS, AgentConfig

        max_actions = int(DATASET_DEFAULTS[dataset].get("max_actions", AgentConfig.max_actions))
    env = NavEnv(graphs, store, max_actions)
    with torch.no_grad():
        metrics, preds = evaluate(agent.to(torch_device), episodes, env, encoder, batch_size, torch_device)
    return metrics, preds, skips
