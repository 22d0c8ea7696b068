"""Files shipped inside the package (``rovapp/data/``), named ``package:NAME`` in settings.

``package:config.toml`` is the paper's tank mission, the repository's ``config.toml`` (a link
to this file), so a plugin's folder can layer a small overlay on it without a copy:
``rovapp demo --config package:config.toml --config my-overlay.toml``.
``package:contour-fit2felm.json`` is the shipped contour model.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["PACKAGE_PREFIX", "resolve_path"]

PACKAGE_PREFIX = "package:"


def resolve_path(text: str) -> Path:
    """The file ``text`` names: ``package:NAME`` in rovapp's data folder, else a path (``~`` ok)."""
    if text.startswith(PACKAGE_PREFIX):
        return Path(str(resources.files("rovapp") / "data" / text.removeprefix(PACKAGE_PREFIX)))
    return Path(text).expanduser()
