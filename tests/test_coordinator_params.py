"""The packaged default parameters file agrees with the node's declared defaults."""

from __future__ import annotations

import yaml

from coordinator import DEFAULT_PARAMS_FILE
from coordinator.node import FLOAT_PARAMETERS, NODE_NAME, PARAMETERS


def test_default_params_file_matches_declared_defaults() -> None:
    doc = yaml.safe_load(DEFAULT_PARAMS_FILE.read_text())
    params = doc[NODE_NAME]["ros__parameters"]
    assert set(params) == set(PARAMETERS)
    for name, (default, description) in PARAMETERS.items():
        assert params[name] == default, name
        assert type(params[name]) is type(default), name  # a YAML 8 for 8.0 would still load, but keep it exact
        assert description
    assert set(PARAMETERS) >= FLOAT_PARAMETERS
