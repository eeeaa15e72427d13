"""Reading a scenario file safely: bounded size and nesting, UTF-8 text, YAML without aliases or duplicate keys.

A scenario is a small hand-written file, so anything far outside that shape is refused with one line before
it is parsed into Python objects: a binary file, a file of megabytes, thousands of nested levels, a YAML
alias (the way a 500-byte file expands to gigabytes), a key given twice (the second would silently win).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import yaml

MAX_BYTES = 256 * 1024  # a scenario is a few hundred bytes; this is room for long comments
MAX_DEPTH = 16  # the deepest real scenario nests 5 levels (grasp.grip.jaws.<field>)


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the field."""


def read_mapping(path: Path) -> dict[str, Any]:
    """The scenario file's top-level mapping, read with every bound above checked."""
    text = _read_text(path)
    kind = "TOML" if path.suffix == ".toml" else "YAML"
    try:
        data = tomllib.loads(text) if kind == "TOML" else yaml.load(text, Loader=_StrictLoader)  # noqa: S506
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ScenarioError(f"{path}: not valid {kind}: {first}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: nested too deep to be a scenario (at most {MAX_DEPTH} levels)") from None
    if data is None:
        raise ScenarioError(f"{path}: the scenario is empty: give at least one field (the default scenario is "
                            "app/scenarios/pick_and_place.yaml)")
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a mapping of fields at the top level, got a {type(data).__name__}")
    if _depth(data) > MAX_DEPTH:
        raise ScenarioError(f"{path}: nested too deep to be a scenario (at most {MAX_DEPTH} levels)")
    return data


def _read_text(path: Path) -> str:
    try:
        if path.is_dir():
            raise ScenarioError(f"{path}: is a directory, not a scenario file")
        with open(path, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read scenario ({err.strerror or err})") from None
    if len(raw) > MAX_BYTES:
        raise ScenarioError(f"{path}: too large to be a scenario (more than {MAX_BYTES // 1024} KiB)")
    if b"\0" in raw:
        raise ScenarioError(f"{path}: a binary file, not a scenario (it holds NUL bytes)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {err.start})") from None


def _depth(value: Any, level: int = 0) -> int:
    if level > MAX_DEPTH:
        return level
    if isinstance(value, dict):
        return max((_depth(v, level + 1) for v in value.values()), default=level + 1)
    if isinstance(value, list):
        return max((_depth(v, level + 1) for v in value), default=level + 1)
    return level


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses aliases, duplicate keys and deep nesting while composing."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._level = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f"aliases (*name) are not allowed in a scenario (line {mark.line + 1})")
        self._level += 1
        if self._level > MAX_DEPTH:
            raise RecursionError
        try:
            return super().compose_node(parent, index)
        finally:
            self._level -= 1

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, str):
                raise yaml.YAMLError(f"field names must be text, got {key!r:.40} (line {key_node.start_mark.line + 1})")
            if key in seen:
                raise yaml.YAMLError(f"field '{key:.40}' given twice (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)
