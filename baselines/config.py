"""Reading configs/ safely: YAML through the safe loader, unknown keys named with their file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


class ConfigError(ValueError):
    """A config file that is missing, unreadable or does not fit what it configures."""


def load_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping from `path` (safe loader: no Python objects), or a ConfigError."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        with path.open(encoding="utf-8") as stream:
            content = yaml.safe_load(stream)
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: not valid YAML: {error}") from error
    except Exception as error:
        # PyYAML's constructors raise ValueError, TypeError, IndexError, AttributeError or
        # RecursionError for tags and values such as `!!float abc`, `!!timestamp` or 2020-13-45
        raise ConfigError(f"{path}: not valid YAML: {type(error).__name__}: {error}") from error
    if content is None:
        return {}
    if not isinstance(content, dict):
        raise ConfigError(
            f"{path}: expected a mapping at the top level, got {type(content).__name__}"
        )
    return content
