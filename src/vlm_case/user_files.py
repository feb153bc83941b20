"""Reading a user's files: regular files only, bounded in size, YAML bounded in shape.

Every file a user names (a configuration, a scenario file, a route CSV, an OpenDRIVE map, a
label file) is read here, and treated as hostile until it has been read:

- **only a regular file** is opened, so a FIFO, a device (``/dev/zero``, ``/dev/urandom``), a
  socket or a folder is refused at once instead of blocking or filling memory; the file is
  opened without blocking and checked again once open, so one swapped in between is refused
  too;
- **at most a limit** of bytes is read (the size is checked before reading, and the read is
  capped, so a file that grows while it is read is refused as well);
- **YAML is bounded in shape**: a document whose aliases expand to more than
  :data:`YAML_MAX_VALUES` values (an "alias bomb" of a few hundred bytes can stand for
  billions), that nests deeper than :data:`YAML_MAX_DEPTH` levels, refers to itself, or
  uses a list or mapping as a key is refused before anything walks it;
- **every message names the file**, shown so that any path prints (a NUL or an undecodable
  byte in a name is escaped, not an error of its own).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from vlm_case.validation import ConfigError

TEXT_MAX_BYTES = 64 << 20
"""The largest text file read by default (a route CSV is about 100 kB, a map 3 MB)."""
CONFIG_MAX_BYTES = 8 << 20
"""The largest configuration or scenario file read."""
YAML_MAX_VALUES = 1_000_000
"""The most values a YAML document may stand for once its aliases are expanded."""
YAML_MAX_DEPTH = 64
"""The deepest nesting of lists and mappings a YAML document may have."""

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def shown_path(path: str | bytes | os.PathLike[str]) -> str:
    """``path`` as text that always prints: a NUL, a control character or a byte that is not
    UTF-8 (a lone surrogate in the ``str``) is written as an escape."""
    text = os.fsdecode(path) if isinstance(path, str | bytes | os.PathLike) else str(path)
    safe = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return re.sub(r"[\x00-\x1f\x7f]", lambda m: f"\\x{ord(m.group()):02x}", safe)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def read_user_bytes(
    path: Path, what: str, error: type[ValueError] = ConfigError, max_bytes: int = TEXT_MAX_BYTES
) -> bytes:
    """The bytes of a user's regular file of at most ``max_bytes``.

    Raises:
        error: naming the file: not a usable path, missing or unreadable, not a regular file
            (a folder, a FIFO, a device), or larger than ``max_bytes``.
    """
    shown = shown_path(path)
    limit = f"{max_bytes >> 20} MiB" if max_bytes >= 1 << 20 else f"{max_bytes} bytes"
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except ValueError as problem:  # a NUL in the name, or one the file system cannot encode
        raise error(f"{shown}: not a usable path ({problem}); expected a {what}") from None
    except OSError as problem:
        reason = problem.strerror or type(problem).__name__
        raise error(f"{shown}: cannot read {what} ({reason})") from None
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise error(f"{shown}: is {_kind(status.st_mode)}, not a file; expected a {what}")
        if status.st_size > max_bytes:
            raise error(f"{shown}: {status.st_size} bytes, over the {limit} a {what} may have")
        chunks: list[bytes] = []
        read = 0
        while chunk := os.read(descriptor, min(1 << 20, max_bytes + 1 - read)):
            chunks.append(chunk)
            read += len(chunk)
            if read > max_bytes:
                raise error(f"{shown}: grew over the {limit} a {what} may have while read")
    except OSError as problem:
        reason = problem.strerror or type(problem).__name__
        raise error(f"{shown}: cannot read {what} ({reason})") from None
    finally:
        os.close(descriptor)
    return b"".join(chunks)


def read_text_file(
    path: Path, what: str, error: type[ValueError] = ConfigError, max_bytes: int = TEXT_MAX_BYTES
) -> str:
    """The UTF-8 text of a user's regular file (see :func:`read_user_bytes`).

    Args:
        path: the file.
        what: what the file should be, for the message (e.g. "route file").
        error: the exception type to raise.
        max_bytes: the largest file accepted.
    """
    data = read_user_bytes(path, what, error, max_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as problem:
        raise error(
            f"{shown_path(path)}: not a UTF-8 text file (byte {problem.start}); expected a {what}"
        ) from None


class _StrictLoader(yaml.SafeLoader):
    """YAML's safe loader, bounded: no key given twice in one mapping (YAML forbids it, but
    PyYAML keeps the last value silently), no list or mapping as a key, floats as YAML 1.2
    writes them (``1e-3``, ``1.0e308``), and a document's shape checked before it is built."""

    def get_single_data(self) -> Any:
        node = self.get_single_node()
        if node is None:
            return None
        _check_shape(node)
        return self.construct_document(node)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [item for pair in node.value for item in pair]
    return []


def _check_shape(root: yaml.Node) -> None:
    """Refuse a document that stands for too many values, nests too deep or refers to itself
    (one pass over its distinct nodes, whatever its aliases expand to)."""
    values: dict[int, int] = {}
    depth: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        key = id(node)
        if finished:
            children = _children(node)
            values[key] = 1 + sum(values[id(child)] for child in children)
            depth[key] = 1 + max((depth[id(child)] for child in children), default=0)
            open_nodes.discard(key)
            line = node.start_mark.line + 1
            if values[key] > YAML_MAX_VALUES:
                raise ConfigError(
                    f"line {line}: its aliases (*name) expand to more than {YAML_MAX_VALUES} "
                    "values; refused"
                )
            if depth[key] > YAML_MAX_DEPTH:
                raise ConfigError(f"line {line}: nested deeper than {YAML_MAX_DEPTH} levels")
            continue
        if key in values:
            continue
        if key in open_nodes:
            raise ConfigError(f"line {node.start_mark.line + 1}: an alias refers to itself")
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((child, False) for child in _children(node) if id(child) not in values)


def _strict_mapping(loader: _StrictLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    loader.flatten_mapping(node)
    seen: set[Any] = set()
    for key_node, _ in node.value:
        line = key_node.start_mark.line + 1
        if not isinstance(key_node, yaml.ScalarNode):
            raise ConfigError(f"line {line}: a key must be a name, not a list or mapping")
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise ConfigError(f"duplicate key {key!r} (line {line})")
        seen.add(key)
    return dict(loader.construct_mapping(node, deep=True))


def _bounded_int(loader: _StrictLoader, node: yaml.ScalarNode) -> int:
    """An integer, or the line where one is too long for Python to read."""
    try:
        return int(loader.construct_yaml_int(node))
    except ValueError as error:
        raise ConfigError(f"line {node.start_mark.line + 1}: {error}") from None


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _strict_mapping)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _bounded_int)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _one_line(error: yaml.YAMLError) -> str:
    """A YAML error on one line: where, and what is wrong there."""
    if isinstance(error, yaml.MarkedYAMLError) and error.problem_mark is not None:
        mark = error.problem_mark
        what = " ".join(part for part in (error.context, error.problem) if part)
        return f"line {mark.line + 1}, column {mark.column + 1}: {what}"
    return " ".join(str(error).split())


def load_yaml_text(text: str, source: str) -> Any:
    """Parse YAML strictly and boundedly (safe types only, see :class:`_StrictLoader`);
    every error names ``source``."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # a SafeLoader: no arbitrary objects
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{source}: not valid YAML ({_one_line(error)})") from None
    except RecursionError:
        raise ConfigError(f"{source}: nested deeper than {YAML_MAX_DEPTH} levels") from None
    except (ValueError, OverflowError, TypeError) as error:  # e.g. a 5,000-digit integer
        raise ConfigError(f"{source}: a value YAML cannot read ({error})") from None


def load_yaml_mapping(path: Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping; empty files give an empty mapping."""
    text = read_text_file(path, "configuration file", max_bytes=CONFIG_MAX_BYTES)
    shown = shown_path(path)
    data = load_yaml_text(text, shown)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{shown}: the top level must be a mapping, got {type(data).__name__}")
    return data
