"""The plugin host: loading, registration, selection by name, contract checks, errors."""

from __future__ import annotations

import importlib.metadata as metadata
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import pytest

from viewatlas.core.contracts import Code
from viewatlas.core.errors import PluginError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.host import PluginHost


class Upper:
    """A toy view encoder (its contract: encode(view) -> Code)."""

    def __init__(self, options: Any, context: Any) -> None:
        self.options = options

    def encode(self, view: Any) -> Code:
        import numpy as np

        return Code("U", np.zeros((1, 2), dtype=np.float32), fov=3.14, max_range=10.0)


@dataclass(frozen=True)
class UpperOptions:
    depth: int = 2


class EncoderPlugin:
    @hookimpl
    def viewatlas_register_view_encoder(self, registry: Registry) -> None:
        registry.add("upper", Upper, options=UpperOptions, summary="A toy encoder.")


class SameNamePlugin:
    @hookimpl
    def viewatlas_register_view_encoder(self, registry: Registry) -> None:
        registry.add("upper", Upper)


class MisspeltPlugin:
    @hookimpl
    def viewatlas_register_sensr(self, registry: Registry) -> None:
        pass


class RaisingFactoryPlugin:
    @hookimpl
    def viewatlas_register_view_encoder(self, registry: Registry) -> None:
        def explode(options: Any, context: Any) -> Any:
            raise RuntimeError("no lens")

        registry.add("exploding", explode)


class NoContractPlugin:
    @hookimpl
    def viewatlas_register_view_encoder(self, registry: Registry) -> None:
        registry.add("lazy", lambda options, context: SimpleNamespace(name="lazy"))


def test_default_plugins_come_from_entry_points() -> None:
    host = PluginHost()
    names = [p.name for p in host.plugins]
    assert "range1d" in names and "images" in names
    impl = host.implementation("sensor", "range1d")
    assert impl.provenance.distribution == "viewatlas"
    assert impl.module == "viewatlas_plugins.range1d"
    assert host.registry("sensor").frozen


def test_a_plugin_object_registers_and_builds_with_options() -> None:
    host = PluginHost([("enc", EncoderPlugin())], entry_points=False)
    impl = host.implementation("view_encoder", "upper")
    assert impl.provenance.plugin == "enc"
    encoder = host.build("view_encoder", "upper", {"depth": 5}, None)
    assert encoder.options == UpperOptions(depth=5)


def test_duplicate_names_are_an_error_naming_both_plugins() -> None:
    with pytest.raises(
        PluginError, match=r"'upper' is registered twice: by plugin 'a' and by plugin 'b'"
    ):
        PluginHost([("a", EncoderPlugin()), ("b", SameNamePlugin())], entry_points=False)


def test_unknown_name_lists_the_names_and_the_nearest_match() -> None:
    host = PluginHost([("enc", EncoderPlugin())], entry_points=False)
    with pytest.raises(
        PluginError,
        match=r"no view_encoder named 'uper'; available: 'upper'\. Did you mean 'upper'\?",
    ):
        host.implementation("view_encoder", "uper")


def test_misspelt_hook_is_caught_by_check_pending() -> None:
    with pytest.raises(PluginError, match=r"plugin 'typo'.*viewatlas_register_sensr"):
        PluginHost([("typo", MisspeltPlugin())], entry_points=False)


def test_a_factory_that_raises_names_the_plugin_and_the_slot() -> None:
    host = PluginHost([("boom", RaisingFactoryPlugin())], entry_points=False)
    with pytest.raises(
        PluginError,
        match=r"view_encoder 'exploding' from plugin 'boom' failed to start: RuntimeError: no lens",
    ):
        host.build("view_encoder", "exploding", {}, None)


def test_a_component_without_the_contract_is_rejected_before_the_run() -> None:
    host = PluginHost([("lazy", NoContractPlugin())], entry_points=False)
    with pytest.raises(
        PluginError, match=r"does not satisfy the ViewEncoder contract: it has no 'encode'"
    ):
        host.build("view_encoder", "lazy", {}, None)


def test_unknown_option_of_the_selected_plugin_is_a_config_error() -> None:
    host = PluginHost([("enc", EncoderPlugin())], entry_points=False)
    from viewatlas.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"unknown option 'dept' for view_encoder 'upper'"):
        host.build("view_encoder", "upper", {"dept": 1}, None)


def test_selection_by_module_attr_spec() -> None:
    host = PluginHost(entry_points=False)
    impl = host.implementation("view_encoder", "test_host:Upper")
    assert impl.factory is Upper
    with pytest.raises(PluginError, match=r"failed to import 'no_such_module_xyz'"):
        host.implementation("view_encoder", "no_such_module_xyz:Thing")
    with pytest.raises(PluginError, match=r"has no 'Nope'"):
        host.implementation("view_encoder", "test_host:Nope")


def test_an_entry_point_that_fails_to_import_is_a_hard_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    broken = metadata.EntryPoint(
        name="broken-sensor", value="no_such_module_abc", group="viewatlas.plugins"
    )
    monkeypatch.setattr(metadata, "entry_points", lambda group: [broken])
    with pytest.raises(
        PluginError, match=r"plugin 'broken-sensor'.* failed to import 'no_such_module_abc'"
    ):
        PluginHost()


def test_unknown_slot_is_an_error() -> None:
    host = PluginHost(entry_points=False)
    with pytest.raises(PluginError, match="no slot named 'sensors'"):
        host.registry("sensors")
