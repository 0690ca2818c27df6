"""Inspecting a built SyFiS dataset: statistics, validation, samples and an HTML report.

Modules, one job each: :mod:`.dataset` (the folder and its ``meta/info.json``), :mod:`.stats` (the
summary numbers), :mod:`.schema` and :mod:`.validate` (checks), :mod:`.where` (the ``--where`` filter
language), :mod:`.samples` (deterministic samples, word mentions), :mod:`.context` (R2R / FG-R2R text of
a step), :mod:`.charts` and :mod:`.html` (the report), :mod:`.tables` (terminal output), :mod:`.run`
(what `syfis inspect` does, in order).
"""

from syfis.inspect.dataset import BuiltDataset, DatasetInfo
from syfis.inspect.stats import summarize
from syfis.inspect.validate import validate_dataset

__all__ = ["BuiltDataset", "DatasetInfo", "summarize", "validate_dataset"]
