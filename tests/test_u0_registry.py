"""The registry finds plug-in families through package entry points, never by a name hard-coded in u0."""

import pytest

from u0 import registry


def test_baselines_come_in_through_the_entry_point_group():
    assert "baselines" in registry._plugin_modules()
    assert {"openvla", "pi05", "groot_n15", "u0"} <= set(registry.available("policy"))
    src = open(registry.__file__).read()
    assert '"baselines"' not in src  # u0 does not name the packages built on it


def test_unknown_names_list_the_registered_ones():
    with pytest.raises(KeyError, match="registered policys: .*openvla"):
        registry.get("policy", "nope")
    with pytest.raises(KeyError, match="valid kinds"):
        registry.get("optimizer", "adam")
