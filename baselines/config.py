"""Reading configs/ safely: every YAML config of the project goes through `load_yaml`.

`load_yaml` is the one reader of the project's YAML (configs/controllers.yaml, compare.yaml, the
RL Zoo hyperparameter files, robustness configs). It is PyYAML's safe loader (no Python objects)
within bounds, so that a config from a stranger can neither hang a reader nor mean something
other than it reads as:

- at most `MAX_CONFIG_BYTES` bytes, read as strict UTF-8;
- at most `MAX_CONFIG_NODES` nodes *as expanded*: an alias counts as the nodes of what it stands
  for, so a "billion laughs" file (ten aliases of ten aliases of ...) is refused while it is
  composed, before anything is constructed. The safe loader itself builds such a file in
  microseconds (the aliases share objects), but whatever walks, copies, prints or serialises the
  result afterwards (deepcopy, pprint, json.dumps) expands it: gigabytes and hours. An alias of a
  node that contains it (a recursive structure) is refused as well;
- nesting at most `MAX_CONFIG_DEPTH` levels deep (the composer recurses per level);
- every mapping key a string (an unquoted `on:` / `yes:` / `1:` key is a bool or an int in YAML
  1.1, and no config of the project has non-string keys), and no key twice in one mapping
  (PyYAML keeps the last silently: the first value would be ignored without a word). Merge keys
  (`<<: *base`) are YAML's way to override and stay allowed.

Every refusal is a `ConfigError` (a ValueError) naming the file, and the line where it can.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

#: The largest config file read (bytes). The shipped ones are under 10 kB; PyYAML's pure-Python
#: parser takes seconds per megabyte.
MAX_CONFIG_BYTES = 1_000_000
#: The most YAML nodes (scalars, lists, mappings) a config may expand to, aliases counted as what
#: they stand for. The shipped configs have a few hundred.
MAX_CONFIG_NODES = 20_000
#: The deepest nesting of lists / mappings a config may have. The shipped configs nest 4 deep.
MAX_CONFIG_DEPTH = 50

_STR_TAG = "tag:yaml.org,2002:str"
_MERGE_TAG = "tag:yaml.org,2002:merge"


class ConfigError(ValueError):
    """A config file that is missing, unreadable or does not fit what it configures."""


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader, checking the bounds while it composes the node graph (before any
    object is constructed): expanded size, depth, recursive aliases, string and unique keys."""

    def __init__(self, text: str, source: str) -> None:
        super().__init__(text)
        self.name = source  # (PyYAML's marks name the stream: the file, not "<unicode string>")
        self._source = source
        self._depth = 0
        self._total = 0
        #: id(node) -> the number of nodes it expands to (itself and, recursively, its children)
        self._sizes: dict[int, int] = {}
        #: anchors of the collections being composed: an alias of one is a recursive structure
        self._open_anchors: set[str] = set()

    def _refuse(self, message: str, mark: Any) -> ConfigError:
        line = f"line {mark.line + 1}: " if mark is not None else ""
        return ConfigError(f"{self._source}: {line}{message}")

    def _count(self, nodes: int, mark: Any) -> None:
        self._total += nodes
        if self._total > MAX_CONFIG_NODES:
            raise self._refuse(
                f"the config expands to more than {MAX_CONFIG_NODES} YAML nodes (aliases "
                "counted as what they stand for); refused without expanding it",
                mark,
            )

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self._open_anchors:
                raise self._refuse(
                    f"alias *{event.anchor} refers to a node that contains it (a recursive "
                    "structure, which no config needs)",
                    event.start_mark,
                )
            node = super().compose_node(parent, index)  # (PyYAML refuses an undefined alias)
            self._count(self._sizes[id(node)], event.start_mark)
            return node
        self._depth += 1
        if self._depth > MAX_CONFIG_DEPTH:
            raise self._refuse(f"nested more than {MAX_CONFIG_DEPTH} levels deep", event.start_mark)
        self._count(1, event.start_mark)
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            self._open_anchors.add(anchor)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if anchor is not None:
                self._open_anchors.discard(anchor)
        if node is not None:
            children: list[Node] = []
            if isinstance(node, MappingNode):
                children = [item for pair in node.value for item in pair]
            elif not isinstance(node, ScalarNode):
                children = list(node.value)
            self._sizes[id(node)] = 1 + sum(self._sizes[id(child)] for child in children)
        return node

    def compose_mapping_node(self, anchor: str | None) -> MappingNode:
        node = super().compose_mapping_node(anchor)
        seen: dict[str, Any] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:  # (`<<: *base`: merged keys may be overridden)
                continue
            if not isinstance(key_node, ScalarNode):
                raise self._refuse(
                    "a mapping key that is a list or mapping; every key of a config is a name",
                    key_node.start_mark,
                )
            if key_node.tag != _STR_TAG:
                raise self._refuse(
                    f"mapping key {key_node.value!r} is not a string (YAML reads it as "
                    f"{key_node.tag.rpartition(':')[2]}); every key of a config is a name: "
                    f"quote it ('{key_node.value}') if a string is meant",
                    key_node.start_mark,
                )
            if key_node.value in seen:
                raise self._refuse(
                    f"duplicate key {key_node.value!r} (first at line "
                    f"{seen[key_node.value].line + 1}); YAML would keep only the last value",
                    key_node.start_mark,
                )
            seen[key_node.value] = key_node.start_mark
        return node


def load_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping from `path` (the safe loader within the bounds the module describes), or a
    ConfigError naming the file."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    if not path.is_file():
        raise ConfigError(f"{path}: not a regular file (a config must be a YAML file)")
    try:
        with path.open("rb") as stream:
            data = stream.read(MAX_CONFIG_BYTES + 1)  # (no more than the bound is ever read)
        size = path.stat().st_size
    except OSError as error:
        raise ConfigError(f"{path}: cannot read: {error.strerror or error}") from error
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"{path}: {max(size, len(data))} bytes; a config file may hold at most "
            f"{MAX_CONFIG_BYTES} bytes"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ConfigError(f"{path}: not UTF-8 text: {error}") from error
    loader = None
    try:
        loader = _BoundedLoader(text, str(path))  # (PyYAML's reader checks the characters here)
        content = loader.get_single_data()
    except ConfigError:
        raise
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML: {error}") from error
    except Exception as error:
        # PyYAML's constructors raise ValueError, TypeError, IndexError, AttributeError or
        # RecursionError for tags and values such as `!!float abc`, `!!timestamp` or 2020-13-45
        raise ConfigError(f"{path}: not valid YAML: {type(error).__name__}: {error}") from error
    finally:
        if loader is not None:
            loader.dispose()
    if content is None:
        return {}
    if not isinstance(content, dict):
        raise ConfigError(
            f"{path}: expected a mapping at the top level, got {type(content).__name__}"
        )
    return content


__all__ = [
    "CONFIG_DIR",
    "MAX_CONFIG_BYTES",
    "MAX_CONFIG_DEPTH",
    "MAX_CONFIG_NODES",
    "ConfigError",
    "load_yaml",
]
