"""The generated parts of docs/ are what the code gives: docs/stack.md's graph of the stack,
from the service specs (docs/configuration.md: test_config_reference.py)."""

from __future__ import annotations

import pytest

from zennav.docs_gen import BEGIN, DOCS, END, DocsError, splice, stack
from zennav.registry import SPECS


def test_splice_replaces_what_stands_between_the_markers() -> None:
    doc = f"# A\n\nbefore\n{BEGIN}\nold\nlines\n{END}\nafter\n"
    assert splice(doc, "new\n") == f"# A\n\nbefore\n{BEGIN}\nnew\n{END}\nafter\n"
    assert splice(splice(doc, "new"), "new") == splice(doc, "new")


@pytest.mark.parametrize("doc", ["no markers", f"{BEGIN} only", f"{END} {BEGIN}"])
def test_a_doc_without_its_markers_is_an_error(doc: str) -> None:
    with pytest.raises(DocsError, match="no '<!-- generated"):
        splice(doc, "x")


def test_docs_stack_md_holds_the_graph_of_the_current_specs() -> None:
    text = (DOCS / "stack.md").read_text()
    assert text == stack(text), "docs/stack.md's graph differs from the specs: run `make docs`"
    for s in SPECS:
        assert f"| {s.name} | {s.role} |" in text
    assert "The lockstep order: map_server -> keypoint_manager -> global_planner" in text
