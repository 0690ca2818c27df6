"""Configs as frozen dataclasses: a preset, refined by a YAML/JSON file, refined by keyword overrides.

Shared by the translator's and the agent's configs; every mistake in a file or an override is a
``DataError`` naming where it came from and what is wrong.
"""

from __future__ import annotations

import json
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import ClassVar, TypeVar

from syfis.errors import DataError

C = TypeVar("C", bound="DataclassConfig")


class DataclassConfig:
    """Mixin for a (frozen) config dataclass: dict round trip and checked overrides.

    ``KIND`` names the config in error messages ("unknown agent config keys: ...").
    """

    KIND: ClassVar[str] = "config"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls: type[C], data: dict, source: str = "config") -> C:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DataError(source, "", f"unknown {cls.KIND} config keys: {', '.join(unknown)}",
                            f"known keys: {', '.join(sorted(known))}")
        try:
            return cls(**data)
        except (TypeError, ValueError) as e:
            raise DataError(source, "", f"invalid {cls.KIND} config: {e}") from None

    def override(self: C, **changes) -> C:
        """A copy with ``changes`` applied; None values are ignored (an option left unset)."""
        changes = {k: v for k, v in changes.items() if v is not None}
        try:
            return replace(self, **changes)
        except (TypeError, ValueError) as e:
            raise DataError("config", "", f"invalid {self.KIND} config: {e}") from None


def check_budget(name: str, value: int, flag: str) -> None:
    """A training budget must be at least one step: zero or less would save an untrained checkpoint as
    if it were a result (``flag`` is the option that sets it)."""
    if value <= 0:
        raise ValueError(f"{name} must be at least 1, got {value} ({flag} / the config's {name}: with no "
                         "training the checkpoint would be the untrained model)")


def read_config_file(path: str | Path) -> dict:
    """The mapping of config keys to values that a JSON (``.json``) or YAML (anything else) file holds."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise DataError(path, "", f"cannot read config: {e}") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise DataError(path, "", f"not valid JSON: {e}") from None
    else:
        import yaml

        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as e:
            raise DataError(path, "", f"not valid YAML: {' '.join(str(e).split())}") from None
    if not isinstance(data, dict):
        raise DataError(path, "", "a config file must hold a mapping of config keys to values")
    return data


def load_preset_config(presets: dict[str, C], preset: str, path: str | Path | None = None,
                       **overrides) -> C:
    """``presets[preset]``, refined by the file at ``path``, refined by ``overrides`` (None: unset)."""
    if preset not in presets:
        raise DataError("--preset", preset, "unknown preset", f"choose one of {', '.join(presets)}")
    config = presets[preset]
    if path is not None:
        data = read_config_file(path)
        config = type(config).from_dict({**config.to_dict(), **data}, source=str(path))
    return config.override(**overrides)
