"""The generated parts of docs/: the configuration reference (docs/configuration.md, from the
config classes) and the stack's graph in docs/stack.md (from the service specs), so neither
can drift from the code. ``python -m zennav.docs_gen`` (``make docs``) writes them; a test
fails when they differ."""

from __future__ import annotations

from pathlib import Path

from zennav.config_reference import render
from zennav.defaults_cmd import reference_sections
from zennav.registry import markdown as graph

DOCS = Path(__file__).resolve().parents[1] / "docs"
BEGIN = "<!-- generated from the service specs by `make docs`: do not edit -->"
END = "<!-- end of the generated graph -->"


class DocsError(ValueError):
    """A doc lacks the markers its generated part goes between."""


def splice(doc: str, generated: str) -> str:
    """``doc`` with what stands between BEGIN and END replaced by ``generated``."""
    head, begin, rest = doc.partition(BEGIN)
    _, end, tail = rest.partition(END)
    if not (begin and end):
        raise DocsError(f"no {BEGIN!r} ... {END!r} in the doc")
    return f"{head}{BEGIN}\n{generated.strip()}\n{END}{tail}"


def configuration() -> str:
    """docs/configuration.md as the config classes give it."""
    return render(reference_sections())


def stack(current: str) -> str:
    """docs/stack.md, ``current``, with the stack's graph as the specs give it."""
    return splice(current, graph())


def main() -> int:
    (DOCS / "configuration.md").write_text(configuration())
    path = DOCS / "stack.md"
    path.write_text(stack(path.read_text()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
