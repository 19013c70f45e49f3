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


def _construct_int(loader, node):
    """YAML ints, refused beyond 100 characters (Python will not read 5000 digits, and no scene needs them)."""
    if len(node.value) > 100:
        raise SceneError(f"<scene>: a whole number of {len(node.value)} characters at line "
                         f"{node.start_mark.line + 1}, got {_show(node.value)}")
    return yaml.SafeLoader.construct_yaml_int(loader, node)


_SafeLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)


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


MAX_NODES = 200_000
"""Most YAML nodes a scene may expand to, aliases counted at every use (a scene of many bodies has a few
thousand; an alias bomb of a kilobyte expands to billions)."""


def _expanded_size(root) -> int:
    """Number of nodes the document under ``root`` expands to, each alias counted in full, without
    building it (sizes are memoised per node, so shared subtrees cost one visit)."""
    size: dict = {}
    open_: set = set()                    # nodes whose subtree is being sized (a child among them: a cycle)
    stack = [(root, False)]
    while stack:
        node, ready = stack.pop()
        if id(node) in size:
            continue
        kids = ([c for kv in node.value for c in kv] if isinstance(node, yaml.MappingNode)
                else list(node.value) if isinstance(node, yaml.SequenceNode) else [])
        if ready or not kids:
            size[id(node)] = min(1 + sum(size.get(id(c), 1) for c in kids), 10 * MAX_NODES)
            open_.discard(id(node))
            continue
        if id(node) in open_ or any(id(c) in open_ for c in kids):
            mark = node.start_mark
            raise SceneError(f"<scene>: a YAML alias refers to a node that contains it (line {mark.line + 1}); "
                             "a scene cannot be infinitely nested")
        open_.add(id(node))
        stack.append((node, True))
        stack.extend((c, False) for c in kids if id(c) not in size)
    return size[id(root)]


MAX_DEPTH = 64
"""Deepest nesting of flow collections ([...], {...}) a scene may have (the YAML scanner's work grows
with the square of the depth: 2000 levels took seconds)."""


def _check_depth(text: str) -> None:
    """Raise if the flow nesting (brackets outside quotes and comments) is deeper than MAX_DEPTH."""
    depth, quote, line = 0, "", 1
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            if quote == "#":
                quote = ""
        elif quote:
            if quote == '"' and c == "\\":
                i += 1
            elif c == quote and quote != "#":
                quote = ""
        elif c in "\"'" and (i == 0 or text[i - 1] in " \t\n[{,:-"):
            quote = c
        elif c == "#" and (i == 0 or text[i - 1] in " \t\n"):
            quote = "#"
        elif c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise SceneError(f"<scene>: not valid YAML at line {line}: nested deeper than {MAX_DEPTH} "
                                 "levels of [ ] or { }")
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1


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
    _check_depth(text)
    loader = None
    try:
        loader = _SafeLoader(text)   # its reader rejects unprintable characters (a NUL byte) here
        node = loader.get_single_node()
        if node is None:
            return None
        n = _expanded_size(node)
        if n > MAX_NODES:
            raise SceneError(f"<scene>: the YAML expands to {'more than ' if n >= 10 * MAX_NODES else ''}{n} "
                             f"nodes (aliases counted at every use), over the limit of {MAX_NODES}; a scene needs "
                             "no alias expansions this large (an alias bomb?)")
        _check_keys(loader, node)
        return loader.construct_document(node)
    except yaml.reader.ReaderError as e:   # a character YAML does not allow (NUL, other controls)
        pos = int(getattr(e, "position", 0) or 0)
        line = text.count("\n", 0, pos) + 1
        column = pos - (text.rfind("\n", 0, pos) + 1) + 1
        char = e.character if isinstance(e.character, str) else chr(e.character or 0)
        raise SceneError(f"<scene>: not valid YAML at line {line}, column {column}: the character "
                         f"U+{ord(char):04X} is not allowed in YAML (a control character), got "
                         f"{_show(text.splitlines()[line - 1][:40] if text.splitlines() else '')}") from None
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
        if loader is not None:
            loader.dispose()
