"""The ``syfis build`` command line that rebuilds a split, from the config its ``meta/info.json`` saved.

``syfis inspect --validate`` prints it beside the problems, so the advice "rebuild" is a command to
paste, not a search through the options the build once had.
"""

from __future__ import annotations

import shlex
from pathlib import Path

from syfis.builder.config import DEFAULT_TRAJECTORIES_PER_SHARD, PATH_FLAGS
from syfis.dataset import recorded_path

# config keys that are no flag of `syfis build` (set through --config only), with their default
CONFIG_ONLY = {"trajectories_per_shard": DEFAULT_TRAJECTORIES_PER_SHARD}


def _path_arg(value: str, out: Path) -> str:
    """A recorded (portable) path as the user can type it where they ran inspect: ``~/…`` stays."""
    if value.startswith("~"):
        return value
    path = recorded_path(value, out)
    return str(path) if path is not None else value


def rebuild_command(config: dict, out: str | Path) -> str:
    """``syfis build --split … --out OUT`` with every option of ``config`` that was set (None and False
    are the defaults of every flag and are left out); ``out`` is the dataset folder as the user named it."""
    out = Path(out)
    options = dict(config)
    options.update(options.pop("detector_options", None) or {})
    words = ["syfis", "build"]
    extra = []
    for key, value in options.items():
        if value is None or value is False:
            continue
        if key in CONFIG_ONLY:
            if value != CONFIG_ONLY[key]:
                extra.append(f"{key}: {value}")
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            words.append(flag)
            continue
        if key == "out":
            text = str(out)
        elif key in PATH_FLAGS and isinstance(value, str):
            text = _path_arg(value, out)
        else:
            text = str(value)
        words += [flag, text]
    command = " ".join(w if w.startswith("~/") and " " not in w else shlex.quote(w) for w in words)
    if extra:
        command += f"  (and in a --config file: {', '.join(extra)})"
    return command
