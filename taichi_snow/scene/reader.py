"""The line-tracking YAML reader: scene text -> plain Python plus {dotted key: 1-based line}.

Only plain mappings, lists and scalars are read (no tags, no aliases that contain themselves).
A syntax error is reported at the line of the real problem: an unclosed bracket or quote at
the value it leaves unfinished, not at the line where the parser finally gave up.
"""
from __future__ import annotations

import re
from pathlib import Path

import yaml

from .errors import SceneError

_MAP, _SEQ = "tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"
# Errors whose parser "context" is an unfinished construct: the mark of the construct (or of the
# token before the failure inside it) is where the author went wrong, not where parsing stopped.
_FLOW = {"while parsing a flow mapping": "{", "while parsing a flow sequence": "["}
_UNFINISHED = {"while scanning a quoted scalar": "the quoted string that starts here is never closed",
               "while scanning a simple key": "a key with no ':' after it"}


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponents without a dot (``1e-3``) as floats."""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                              list("-+0123456789"))


def read(path):
    """Read a scene file: (data, lines). A file that cannot be read raises SceneError."""
    src = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(src, None, "<file>", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        why = "no such file" if isinstance(e, FileNotFoundError) else f"cannot read: {e.strerror or e}"
        raise SceneError(src, None, "<file>", why) from None
    return parse(text, src)


def parse(text: str, src: str):
    """Parse YAML into plain python, plus {dotted key: 1-based line}."""
    loader = None
    try:
        loader = _Loader(text)
        root = loader.get_single_node()
        if root is None:
            raise SceneError(src, 1, "<root>", "the file is empty; expected a mapping with at least 'name'")
        if not isinstance(root, yaml.MappingNode):
            kind = "a list" if isinstance(root, yaml.SequenceNode) else f"the value {root.value!r}"
            raise SceneError(src, root.start_mark.line + 1, "<root>",
                             f"expected a mapping at the top level, got {kind}")
        lines = {"<root>": root.start_mark.line + 1}
        return _to_py(loader, root, "", lines, src), lines
    except yaml.YAMLError as e:
        line, problem = _where(e, text)
        raise SceneError(src, line, "<file>", f"not valid YAML: {problem}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _where(e, text):
    """(1-based line, reason) of a YAML error, at the line where the text goes wrong."""
    if isinstance(e, yaml.reader.ReaderError):
        return text.count("\n", 0, e.position) + 1, e.reason
    problem_mark, context_mark = getattr(e, "problem_mark", None), getattr(e, "context_mark", None)
    problem = getattr(e, "problem", None) or getattr(e, "context", None) or str(e)
    context = getattr(e, "context", None)
    if context_mark is not None and problem_mark is not None and problem_mark.line > context_mark.line:
        if context in _FLOW:
            # The value before the failing token is the one left unfinished (a missing ',' or
            # closing bracket after it); it starts on the line to report.
            line = _token_line_before(text, problem_mark) or context_mark.line + 1
            opened = (f"the '{_FLOW[context]}' opened on line {context_mark.line + 1} is not closed"
                      if line != context_mark.line + 1 else f"the '{_FLOW[context]}' opened here is not closed")
            return line, f"{opened} or a ',' is missing ({problem} on line {problem_mark.line + 1})"
        if context in _UNFINISHED:
            return context_mark.line + 1, f"{_UNFINISHED[context]} ({problem} on line {problem_mark.line + 1})"
    mark = problem_mark or context_mark
    return (mark.line + 1 if mark is not None else None), problem


def _token_line_before(text, mark):
    """1-based line where the token before the one at ``mark`` starts (None if not found)."""
    last = None
    try:
        for token in yaml.scan(text, Loader=_Loader):
            if token.start_mark.index >= mark.index:
                break
            if not isinstance(token, (yaml.BlockEndToken, yaml.FlowEntryToken, yaml.ValueToken,
                                      yaml.KeyToken, yaml.StreamEndToken)):
                last = token
    except yaml.YAMLError:
        pass
    return None if last is None else last.start_mark.line + 1


def _show_key(key):
    if key is None:
        return "null"
    return repr(key) if not isinstance(key, bool) else ("true" if key else "false")


def _to_py(loader, node, path, lines, src, above=()):
    if id(node) in above:
        raise SceneError(src, node.start_mark.line + 1, path, "an alias refers to a node that contains it")
    above += (id(node),)
    if not isinstance(node, yaml.ScalarNode) and node.tag not in (_MAP, _SEQ):
        raise SceneError(src, node.start_mark.line + 1, path or "<root>", f"unsupported tag '{node.tag}'")
    if isinstance(node, yaml.MappingNode):
        out = {}
        for knode, vnode in node.value:
            line = knode.start_mark.line + 1
            key = loader.construct_object(knode) if isinstance(knode, yaml.ScalarNode) else None
            if not isinstance(key, str):
                raise SceneError(src, line, path or "<root>", f"keys must be strings, got {_show_key(key)}")
            sub = f"{path}.{key}" if path else key
            if key in out:
                raise SceneError(src, line, sub, f"duplicate key '{key}' (first given on line {lines[sub]})")
            lines[sub] = line
            out[key] = _to_py(loader, vnode, sub, lines, src, above)
        return out
    if isinstance(node, yaml.SequenceNode):
        out = []
        for i, item in enumerate(node.value):
            lines[f"{path}[{i}]"] = item.start_mark.line + 1
            out.append(_to_py(loader, item, f"{path}[{i}]", lines, src, above))
        return out
    return loader.construct_object(node)
