"""docs/navigation-config.toml is valid and matches the defaults it claims to show."""

from __future__ import annotations

import tomllib
from pathlib import Path

from rovapp.config import parse_config
from rovapp.control import NavigationConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "navigation-config.toml"


def test_the_documented_sections_validate_and_are_the_defaults() -> None:
    data = tomllib.loads(DOC.read_text(encoding="utf-8"))
    nav = NavigationConfig.model_validate(
        {"arbiter": data.pop("arbiter"), "mission": data.pop("mission")}
    )
    assert nav == NavigationConfig()
    loaded = parse_config(data, str(DOC))
    assert {i.name for i in loaded.behaviours} == {"heading", "depth", "edge", "cruise", "contour"}
    for inst in loaded.behaviours:
        default = inst.info.config_model()
        doc = inst.config.model_dump()
        if inst.name == "heading":  # 1/90 is written with six digits
            assert abs(doc["controller"]["ge"] - default.model_dump()["controller"]["ge"]) < 1e-6
            doc["controller"]["ge"] = default.model_dump()["controller"]["ge"]
        assert doc == default.model_dump(), inst.name
