"""Fuzzing the parsers of files: config TOML, model files, MCAP recordings.

Property: a broken file is refused with the parser's own error (which the CLI prints without a
traceback), never any other exception.
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rovapp.classifier.modelfile import ModelFileError, load_model
from rovapp.config import load_config, parse_config
from rovapp.errors import ConfigError
from rovapp.ops.replay import RecordingError, read_recording
from rovapp.plugins import PluginRegistry
from tests.fuzz.seeds import ROOT, model_file, recording
from tests.fuzz.strategies import mutated, wire

FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
REGISTRY = PluginRegistry.discover()
SHIPPED = (ROOT / "config.toml").read_bytes()

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True), st.text(max_size=12)
)
toml_values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=12,
)
sections = st.sampled_from(
    ["app", "vehicle", "sim", "mission", "safety", "ops", "arbiter", "sensors", "behaviours"]
)


def _write(data: bytes) -> Path:
    fd, name = tempfile.mkstemp(suffix=".fuzz")
    with open(fd, "wb") as fh:
        fh.write(data)
    return Path(name)


@FUZZ
@given(data=wire(SHIPPED[:1500]))
def test_config_file_bytes_are_refused_with_config_error(data: bytes) -> None:
    path = _write(data)
    try:
        load_config(path, REGISTRY)
    except ConfigError:
        pass
    finally:
        path.unlink()


@FUZZ
@given(section=sections, value=toml_values)
def test_config_values_are_refused_with_config_error(section: str, value: Any) -> None:
    with contextlib.suppress(ConfigError):
        parse_config({section: value}, "fuzz.toml", REGISTRY)


@FUZZ
@given(data=mutated(model_file()))
def test_model_file_bytes_are_refused_with_model_file_error(data: bytes) -> None:
    path = _write(data)
    try:
        load_model(path)
    except ModelFileError:
        pass
    finally:
        path.unlink()


@FUZZ
@given(data=wire(recording()))
def test_recording_bytes_are_refused_with_recording_error(data: bytes) -> None:
    path = _write(data)
    try:
        for item in read_recording([path]):
            assert item.topic.name == "sensors.ping1d"
    except RecordingError:
        pass
    finally:
        path.unlink()
