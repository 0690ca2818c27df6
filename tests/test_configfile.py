"""Config files shared by the translator and the agent: preset < file < overrides, and clear errors."""

from __future__ import annotations

import pytest

from syfis.agent.config import load_config as load_agent_config
from syfis.errors import DataError
from syfis.translator.config import load_config as load_translator_config


@pytest.mark.parametrize("load", [load_agent_config, load_translator_config])
def test_file_refines_preset_and_overrides_refine_file(load, tmp_path):
    yaml_file = tmp_path / "c.yaml"
    yaml_file.write_text("hidden: 64\nseed: 7\n")
    config = load("small", yaml_file, seed=9, lr=None)
    assert (config.hidden, config.seed) == (64, 9)
    assert config.lr == load("small").lr  # None leaves the preset's value
    json_file = tmp_path / "c.json"
    json_file.write_text('{"seed": 3}')
    assert load("small", json_file).seed == 3


@pytest.mark.parametrize("load", [load_agent_config, load_translator_config])
def test_bad_config_files_name_the_file_and_the_reason(load, tmp_path):
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"seed": 3,')
    with pytest.raises(DataError, match=r"bad\.json.*not valid JSON"):
        load("small", bad_json)
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("seed: [3\n")
    with pytest.raises(DataError, match=r"bad\.yaml.*not valid YAML"):
        load("small", bad_yaml)
    listed = tmp_path / "list.yaml"
    listed.write_text("- seed\n")
    with pytest.raises(DataError, match="must hold a mapping"):
        load("small", listed)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("hiden: 64\n")
    with pytest.raises(DataError, match=r"unknown\.yaml.*unknown \w+ config keys: hiden"):
        load("small", unknown)
    with pytest.raises(DataError, match="cannot read config"):
        load("small", tmp_path / "missing.yaml")
    with pytest.raises(DataError, match="unknown preset"):
        load("huge")
    with pytest.raises(DataError, match=r"invalid \w+ config: hidden must be positive"):
        load("small", hidden=-8)
