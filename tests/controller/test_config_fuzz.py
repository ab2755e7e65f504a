"""Hypothesis fuzzing of config files through the pydantic models.

Whatever the bytes of a config file or the shape of the mapping, loading ends in a valid
:class:`SessionConfig` or a :class:`ConfigError` whose message names the problem; never another
exception (a traceback is a bug to the operator).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.config import SessionConfig, load_config, validate_config
from controller.errors import ConfigError

SECTIONS = {
    name: sorted(field.annotation.model_fields)  # type: ignore[union-attr]
    for name, field in SessionConfig.model_fields.items()
    if hasattr(field.annotation, "model_fields")
}
TOP_KEYS = sorted(SessionConfig.model_fields)
LEAF_KEYS = sorted({k for keys in SECTIONS.values() for k in keys})

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.sampled_from(["range_edges", "paper", "gng_edges", "serial", "keep", "replace", ""]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from([*LEAF_KEYS, "x"]), inner, max_size=4),
    ),
    max_leaves=12,
)
sections = st.fixed_dictionaries(
    {}, optional={key: st.dictionaries(st.sampled_from([*keys, "bogus"]), values, max_size=6)
                  for key, keys in SECTIONS.items()},
)  # fmt: skip
mappings = st.one_of(
    sections,
    st.builds(
        lambda a, b: {**a, **b}, sections, st.dictionaries(st.sampled_from(TOP_KEYS), values)
    ),
    st.dictionaries(st.text(max_size=8), values, max_size=5),
)


def _valid_or_config_error(load: Any, source: str) -> None:
    try:
        config = load()
    except ConfigError as err:
        message = str(err)
    else:
        message = ""
    if message:
        assert message.startswith(source), f"the message does not name {source}: {message}"
        return
    assert isinstance(config, SessionConfig)
    assert validate_config(config.model_dump(mode="json")) == config, "no round trip"
    lo, hi = config.coarse.pan_deg
    assert math.isfinite(lo)
    assert math.isfinite(hi)
    assert lo <= hi


@settings(suppress_health_check=[HealthCheck.too_slow])
@given(mappings)
def test_any_mapping_validates_or_is_a_config_error(data: dict[str, Any]) -> None:
    _valid_or_config_error(lambda: validate_config(data, "fuzz.toml"), "fuzz.toml")


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value).replace("inf", "inf").replace("nan", "nan")
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value if v is not None) + "]"
    if isinstance(value, dict):
        items = (f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{ " + ", ".join(items) + " }"
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


@settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(sections)
def test_toml_files_with_any_values_load_or_are_config_errors(
    tmp_path: Path, data: dict[str, Any]
) -> None:
    lines = []
    for section, keys in data.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in keys.items() if v is not None]
    path = tmp_path / "session.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    _valid_or_config_error(lambda: load_config(path), str(path))


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=400), st.text(max_size=400).map(str.encode)))
def test_arbitrary_file_bytes_load_or_are_config_errors(tmp_path: Path, raw: bytes) -> None:
    path = tmp_path / "session.toml"
    path.write_bytes(raw)
    _valid_or_config_error(lambda: load_config(path), str(path))


@pytest.mark.parametrize("raw", [b"\xff\xfe[coarse]\n", b'[coarse]\nstep_deg = "\xc3\x28"\n'])
def test_a_file_that_is_not_utf8_is_a_config_error(tmp_path: Path, raw: bytes) -> None:
    path = tmp_path / "session.toml"
    path.write_bytes(raw)
    with pytest.raises(ConfigError, match=r"session\.toml: not a text file in UTF-8"):
        load_config(path)
