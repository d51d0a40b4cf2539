"""The configuration reference (docs/configuration.md) as Markdown, read from the frozen config
dataclasses themselves, so that it cannot drift from the code.

For every key: its dotted name, type, default (as YAML would write it; ``required`` if none),
unit and meaning. Unit and meaning are the source comments of the field: the one beside it
(``max_speed: float = 1.0  # [m/s] forward``, wrapped onto the next comment lines when it did
not fit), and a comment block on the lines just above it. A comment line after a field's own
comment continues it when the field's comment leaves a parenthesis open, or ends no sentence,
the line begins none (no capital) and was wrapped (the line's first word would not have fitted
within a few columns of the line length); otherwise it begins the next field's block.
A field whose type is a dataclass (or one or None) is a section of its own, walked likewise.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import inspect
import json
import re
import textwrap
import tokenize
import types
import typing
from collections.abc import Mapping
from typing import Any

REQUIRED = "required"  # the default shown for a key that has none
LINE_LENGTH = 100  # the source's line length: a comment wrapped at it goes on below
WRAP_SLACK = 5  # columns short of LINE_LENGTH at which a comment may have been wrapped
HEADER = (
    "# Configuration reference\n"
    "\n"
    "Generated from the config classes by `make docs` (`zennav defaults --markdown`); do not\n"
    "edit by hand. A stack config (configs/stack.yaml) has the top-level keys and one section\n"
    "per service it runs; a key left out takes the default below, an unknown key is an error.\n"
)
BOILERPLATE = re.compile(r"These defaults are the only defaults[^.]*\.\s*")


@dataclasses.dataclass(frozen=True)
class FieldNote:
    """The source comments of one field."""

    beside: str  # the comment beside the field, with its wrapped continuation
    above: str  # the comment block on the lines just above the field


def render(sections: Mapping[str, type[Any]]) -> str:
    """The reference of ``sections`` (dotted prefix -> config dataclass; "" is the top level)
    as Markdown, each section followed by its nested ones."""
    parts = [HEADER]
    for prefix, cls in sections.items():
        parts += _section(prefix, cls, intro="")
    return "\n".join(parts)


def _section(prefix: str, cls: type[Any], intro: str) -> list[str]:
    title = f"`{prefix}`" if prefix else "The top level"
    doc = BOILERPLATE.sub("", " ".join(inspect.cleandoc(cls.__doc__ or "").split())).strip()
    lines = [f"## {title} ({cls.__module__}.{cls.__qualname__})", ""]
    lines += [text + "\n" for text in (intro, doc) if text]
    notes = field_notes(cls)
    hints = typing.get_type_hints(cls)
    rows = ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
    nested: list[tuple[str, type[Any], str]] = []
    for f in dataclasses.fields(cls):
        name = f"{prefix}.{f.name}" if prefix else f.name
        note = notes.get(f.name, FieldNote("", ""))
        sub = _section_class(hints[f.name])
        if sub is not None:
            nested.append((name, sub, _sentences(_split_unit(note.beside)[1], note.above)))
            if not _is_optional(hints[f.name]):
                continue
        unit, meaning = _split_unit(note.beside)
        cells = [f"`{name}`", type_text(hints[f.name]), default_text(f), unit]
        cells.append(_sentences(meaning, note.above))
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    if len(rows) > 2:
        lines += [*rows, ""]
    for name, sub, text in nested:
        lines += _section(name, sub, text)
    return lines


def field_notes(cls: type[Any]) -> dict[str, FieldNote]:
    """Field name -> its source comments, over ``cls`` and its dataclass bases."""
    out: dict[str, FieldNote] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update(_class_notes(klass))
    return out


def _class_notes(cls: type[Any]) -> dict[str, FieldNote]:
    source = textwrap.dedent(inspect.getsource(cls))
    lines = source.splitlines()
    indent = len(inspect.getsource(cls).splitlines()[0]) - len(lines[0])
    comments: dict[int, str] = {}  # line number (1-based) -> comment text
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(iter(source.splitlines(keepends=True)).__next__):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string[1:].strip()
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT):
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    body = ast.parse(source).body[0]
    assert isinstance(body, ast.ClassDef)
    fields = [
        s for s in body.body if isinstance(s, ast.AnnAssign) and isinstance(s.target, ast.Name)
    ]
    out: dict[str, FieldNote] = {}
    claimed: set[int] = set()  # comment lines that continue a field's own comment
    for stmt in fields:
        assert isinstance(stmt.target, ast.Name)
        assert stmt.end_lineno is not None
        own = [comments[n] for n in range(stmt.lineno, stmt.end_lineno + 1) if n in comments]
        n = stmt.end_lineno + 1
        while own and n in comments and n not in code_lines:
            first = n == stmt.end_lineno + 1
            if not _continues(" ".join(own), indent + len(lines[n - 2]), comments[n], first):
                break
            own.append(comments[n])
            claimed.add(n)
            n += 1
        above: list[str] = []
        n = stmt.lineno - 1
        while n in comments and n not in code_lines and n not in claimed:
            above.insert(0, comments[n])
            n -= 1
        out[stmt.target.id] = FieldNote(" ".join(own), " ".join(above))
    return out


def _continues(text: str, previous_width: int, line: str, first: bool) -> bool:
    """Whether the comment line ``line`` goes on with the field comment ``text`` (written so
    far, up to a line ``previous_width`` wide) rather than begin the next field's comment."""
    if text.count("(") > text.count(")"):
        return True
    if text.endswith((".", ")")) or line[:1].isupper():  # a sentence ended, or one begins
        return False
    # The first line goes on only where the text was wrapped: its first word would have come
    # within a few columns of the line length (the wrap is not always at the last column).
    return not first or previous_width + 1 + len(line.split(" ", 1)[0]) > LINE_LENGTH - WRAP_SLACK


def _split_unit(comment: str) -> tuple[str, str]:
    """``[m/s] forward`` -> ("m/s", "forward"); a comment without a unit is all meaning."""
    m = re.match(r"\[([^\]]*)\]\s*(.*)$", comment)
    return (m.group(1), m.group(2)) if m else ("", comment)


def _sentences(first: str, then: str) -> str:
    """Two comments as one text, a full stop between them."""
    if not (first and then):
        return first or then
    return f"{first} {then}" if first.endswith(".") else f"{first}. {then}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _is_optional(hint: Any) -> bool:
    return type(None) in typing.get_args(hint)


def _section_class(hint: Any) -> type[Any] | None:
    """The dataclass a field of this type holds (a section of its own), or None."""
    options = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    if len(options) == 1 and isinstance(options[0], type) and dataclasses.is_dataclass(options[0]):
        return options[0]
    return None


def type_text(hint: Any) -> str:
    """A type as a user writes its value: ``float``, ``"sim" | "wall"``, ``[float, float]``."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is type(None):
        return "null"
    if origin is typing.Literal:
        return " | ".join(json.dumps(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(type_text(a) for a in args)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return " | ".join(json.dumps(m.value) for m in hint)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"[{type_text(args[0])}, ...]"
        return "[" + ", ".join(type_text(a) for a in args) + "]"
    if origin in (list, dict):
        return f"{origin.__name__}[{', '.join(type_text(a) for a in args)}]"
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return "section"
    if isinstance(hint, type):
        return hint.__name__
    return str(hint)


def _plain(value: Any) -> Any:
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def default_text(f: dataclasses.Field[Any]) -> str:
    """The default as it would be written in YAML (JSON flow style); ``required`` if none."""
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return REQUIRED
    return json.dumps(_plain(value))
