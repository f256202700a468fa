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


def test_a_new_backbone_file_registers_without_other_edits(tmp_path, monkeypatch):
    """Adding a backbone is one new file: the registry imports every module of the part packages."""
    import u0.backbones

    path = tmp_path / "zz_probe_vlm.py"
    code = "from u0.registry import register\n\n\n@register('backbone', 'zz_probe_vlm')\n"
    code += "class Probe:\n    pass\n"
    path.write_text(code)
    monkeypatch.setattr(u0.backbones, "__path__", [*u0.backbones.__path__, str(tmp_path)])
    monkeypatch.setattr(registry, "_builtins_loaded", False)
    registry.load_builtins(include_late=False)
    assert registry.get("backbone", "zz_probe_vlm").__name__ == "Probe"
    registry._REGISTRY["backbone"].pop("zz_probe_vlm")
