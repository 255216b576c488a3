"""Cell and robot files: YAML read safely (no duplicate keys, no unknown tags, bounded size and
depth) with the line of every key, and a typed reader that names the file, key and line of each error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from robotpolish.cell.spec import Pose
from robotpolish.errors import CellError

# --------------------------------------------------------------------------- loading


class Node:
    """A YAML mapping or value with the file, key path and line it came from."""

    def __init__(self, value: Any, path: str, line: int | None, file: Path | None, lines: dict):
        self.value, self.path, self.line, self.file, self._lines = value, path, line, file, lines

    def error(self, message: str, key: str | None = None) -> CellError:
        path = self.path if key is None else _join(self.path, key)
        return CellError(message, self.file, path or None, self._lines.get(path, self.line))

    def child(self, key) -> "Node":
        path = _join(self.path, key)
        v = self.value[key]
        return Node(v, path, self._lines.get(path, self.line), self.file, self._lines)


def _join(path: str, key) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


#: the most values a cell file may expand to (aliases included): a billion-laughs file stops here
MAX_YAML_VALUES = 100_000
#: the deepest nesting of mappings and lists a cell file may have
MAX_YAML_DEPTH = 32
#: the largest magnitude of a number in a cell file (in its units): larger is a typing error
MAX_NUMBER = 1e9
#: the largest cell file [bytes]
MAX_CELL_BYTES = 1_000_000

_STANDARD = ("tag:yaml.org,2002:map", "tag:yaml.org,2002:seq")
_SAFE = yaml.SafeLoader("")  # constructs one scalar at a time, with the safe loader's tags only


def _scalar(node) -> Any:
    """The value of a scalar node by the safe loader's rules (unknown tags are errors)."""
    if node.tag not in _SAFE.yaml_constructors:
        raise ValueError(f"unknown tag {node.tag!r}")
    return _SAFE.yaml_constructors[node.tag](_SAFE, node)


def _compose_lines(node, path: str, lines: dict, file, budget: list, depth: int = 0) -> Any:
    """Turn a composed YAML node tree into Python values, recording lines per key path.

    Refuses what a cell file never needs and a hostile one uses: more than
    :data:`MAX_YAML_VALUES` values (aliases expand), nesting deeper than :data:`MAX_YAML_DEPTH`,
    keys that are not text, the same key twice in a mapping, tags the safe loader does not know.
    """
    line = node.start_mark.line + 1
    lines[path] = line
    budget[0] -= 1
    if budget[0] < 0:
        raise CellError(f"the file expands to more than {MAX_YAML_VALUES} values (YAML aliases?)", file, None, line)
    if depth > MAX_YAML_DEPTH:
        raise CellError(f"nested more than {MAX_YAML_DEPTH} levels deep", file, path or None, line)
    if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)) and node.tag not in _STANDARD:
        raise CellError(f"unknown tag {node.tag!r}", file, path or None, line)
    if isinstance(node, yaml.MappingNode):
        out = {}
        for k, v in node.value:
            kline = k.start_mark.line + 1
            if not isinstance(k, yaml.ScalarNode) or k.tag != "tag:yaml.org,2002:str":
                raise CellError("keys must be text", file, path or None, kline)
            key = k.value
            if key in out:
                raise CellError(f"duplicate key {key!r} (the first is on line {lines[_join(path, key)]})",
                                file, _join(path, key), kline)
            out[key] = _compose_lines(v, _join(path, key), lines, file, budget, depth + 1)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_compose_lines(v, _join(path, i), lines, file, budget, depth + 1) for i, v in enumerate(node.value)]
    try:
        return _scalar(node)
    except (yaml.YAMLError, ValueError, TypeError, OverflowError) as exc:
        raise CellError(f"cannot read the value {node.value!r}: {exc}", file, path or None, line) from None


def read_yaml(file: Path) -> tuple[Any, dict]:
    """Read a YAML file with the safe loader; returns (value, {key path: line})."""
    file = Path(file)
    if not file.is_file():
        raise CellError("file not found", file)
    try:
        if file.stat().st_size > MAX_CELL_BYTES:
            raise CellError(f"the file is {file.stat().st_size / 1e6:.1f} MB; a cell file is at most "
                            f"{MAX_CELL_BYTES / 1e6:g} MB (meshes and points go in files of their own)", file)
        text = file.read_text()
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        why = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise CellError(f"not valid YAML: {why}", file, None, line) from None
    except RecursionError:
        raise CellError(f"nested more than {MAX_YAML_DEPTH} levels deep", file) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CellError(f"cannot read: {exc}", file) from None
    lines: dict = {}
    if node is None:
        return None, lines
    return _compose_lines(node, "", lines, file, [MAX_YAML_VALUES]), lines


class Reader:
    """Typed access to a mapping node; remembers which keys were used to reject the rest."""

    def __init__(self, node: Node, scale: float):
        if not isinstance(node.value, dict):
            raise node.error(f"expected a mapping, got {kind_of(node.value)}")
        self.node, self.scale, self.used = node, scale, set()

    def has(self, key: str) -> bool:
        return key in self.node.value and self.node.value[key] is not None

    def _get(self, key, required):
        self.used.add(key)
        if not self.has(key):
            if required:
                raise self.node.error("missing required key", key)
            return None
        return self.node.child(key)

    def sub(self, key, required=True) -> "Reader | None":
        n = self._get(key, required)
        return None if n is None else Reader(n, self.scale)

    def str(self, key, required=True, choices=None, default=None):
        n = self._get(key, required)
        if n is None:
            return default
        if not isinstance(n.value, str):
            raise n.error(f"expected text, got {kind_of(n.value)}")
        if choices is not None and n.value not in choices:
            raise n.error(f"unknown value {n.value!r}; expected one of {', '.join(choices)}")
        return n.value

    def number(self, key, required=True, default=None, length=False, angle=False,
               positive=False, nonneg=False, integer=False, maximum=None):
        """A number at ``key``, converted to SI (``default`` is returned as given: pass it in SI)."""
        n = self._get(key, required)
        if n is None:
            return default
        v = n.value
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise n.error(f"expected {'an integer' if integer else 'a number'}, got {kind_of(v)}")
        if not abs(v) <= MAX_NUMBER:  # NaN and inf too
            raise n.error(f"expected a finite number of at most {MAX_NUMBER:.0e}, got {v:.3g}")
        if positive and v <= 0:
            raise n.error(f"must be > 0, got {v}")
        if nonneg and v < 0:
            raise n.error(f"must be >= 0, got {v}")
        if maximum is not None and v > maximum:
            raise n.error(f"must be <= {maximum}, got {v}")
        if integer:
            return int(v)
        if length:
            return float(v) * self.scale
        if angle:
            return float(np.radians(v))
        return float(v)

    def vector(self, key, size, required=True, default=None, length=False, angle=False, positive=False):
        n = self._get(key, required)
        if n is None:
            return default
        v = n.value
        if not isinstance(v, list) or (size is not None and len(v) != size):
            want = f"a list of {size} numbers" if size else "a list of numbers"
            raise n.error(f"expected {want}, got {kind_of(v)}")
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not abs(x) <= MAX_NUMBER:
                raise n.error(f"expected a finite number of at most {MAX_NUMBER:.0e}, got {kind_of(x)}", i)
            if positive and x <= 0:
                raise n.error(f"must be > 0, got {x}", i)
        a = np.array(v, dtype=float)
        if length:
            a = a * self.scale
        if angle:
            a = np.radians(a)
        return a

    def pose(self, key, required=True) -> Pose:
        r = self.sub(key, required)
        if r is None:
            return Pose()
        p = Pose(r.vector("xyz", 3, required=False, default=np.zeros(3), length=True),
                 r.vector("rpy", 3, required=False, default=np.zeros(3), angle=True))
        r.done()
        return p

    def file(self, key, required=True, suffixes=None) -> Path | None:
        n = self._get(key, required)
        if n is None:
            return None
        if not isinstance(n.value, str):
            raise n.error(f"expected a file path, got {kind_of(n.value)}")
        base = self.node.file.parent if self.node.file else Path.cwd()
        p = (base / n.value).resolve()
        if suffixes and p.suffix.lower() not in suffixes:
            raise n.error(f"expected a {'/'.join(s.lstrip('.').upper() for s in suffixes)} file, got {n.value!r}")
        if not p.is_file():
            raise n.error(f"file not found: {p}")
        return p

    def done(self):
        extra = [k for k in self.node.value if k not in self.used]
        if extra:
            k = extra[0]
            known = ", ".join(sorted(self.used))
            raise self.node.error(f"unknown key {k!r}; expected one of: {known}", k)


def kind_of(v) -> str:
    if v is None:
        return "nothing"
    if isinstance(v, bool):
        return f"a boolean ({v})"
    if isinstance(v, (int, float)):
        return f"a number ({v})"
    if isinstance(v, str):
        return f"text ({v[:40]!r}{'...' if len(v) > 40 else ''})"
    if isinstance(v, list):
        return f"a list of {len(v)}"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


