"""Reading a scene file's YAML safely: no implicit timestamps, no merge keys, no duplicate or non-scalar keys.

Every error is a :class:`~symflex.validate.SceneError` naming the key path
(``<scene>`` for the whole document), the line and what was found.
"""

from __future__ import annotations

import yaml

from .validate import SceneError, _show

__all__ = ["load_yaml"]


class _SafeLoader(yaml.SafeLoader):
    """SafeLoader without YAML's implicit timestamps (2020-01-01 stays a string)."""


_SafeLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:timestamp"]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_MERGE_TAG = "tag:yaml.org,2002:merge"


def _key_path(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


def _check_keys(loader: _SafeLoader, root) -> None:
    """Duplicate keys, merge keys (<<) and non-scalar keys are errors naming the key path."""
    stack, done = [(root, "")], set()
    while stack:
        node, path = stack.pop()
        if id(node) in done:  # an alias of a node already checked
            continue
        done.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            stack.extend((v, f"{path}[{i}]") for i, v in enumerate(node.value))
        elif isinstance(node, yaml.MappingNode):
            first = {}
            for k, v in node.value:
                line = k.start_mark.line + 1
                if k.tag == _MERGE_TAG:
                    raise SceneError(f"{path or '<scene>'}: YAML merge keys are not supported (line {line}), got '<<'")
                if not isinstance(k, yaml.ScalarNode):
                    raise SceneError(f"{path or '<scene>'}: keys must be plain names (line {line}), got a "
                                     f"{'list' if isinstance(k, yaml.SequenceNode) else 'mapping'} as a key")
                key = loader.construct_object(k)
                if key in first:
                    lines = f"line {line}" if first[key] == line else f"lines {first[key]} and {line}"
                    raise SceneError(f"{_key_path(path, key)}: duplicate key ({lines}), got {key!r} twice")
                first[key] = line
                stack.append((v, _key_path(path, key)))


def load_yaml(text: str):
    """The document in ``text``, read safely.

    Parameters
    ----------
    text : str
        YAML text of a scene file.

    Returns
    -------
    object
        The document (None for an empty one).

    Raises
    ------
    SceneError
        On invalid YAML (with line, column and the offending line), merge keys,
        non-scalar or duplicate keys, or nesting too deep.
    """
    loader = _SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_keys(loader, node)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        what = "; ".join(m for m in (getattr(e, "context", None), getattr(e, "problem", None)) if m) or str(e)
        where, got = "", ""
        if mark is not None:
            where = f" at line {mark.line + 1}, column {mark.column + 1}"
            lines = text.splitlines()
            if mark.line < len(lines):
                got = f", got {_show(lines[mark.line].strip())}"
        raise SceneError(f"<scene>: not valid YAML{where}: {' '.join(what.split())}{got}") from None
    except RecursionError:
        raise SceneError("<scene>: not valid YAML: nested too deeply") from None
    finally:
        loader.dispose()
