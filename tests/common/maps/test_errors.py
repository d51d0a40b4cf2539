from __future__ import annotations

import pickle
from pathlib import Path

from common.maps import MapFormatError


def test_message_with_and_without_line() -> None:
    e = MapFormatError(Path("maps/x.map"), "expected 'height N', got 'heigth 12'", 3)
    assert str(e) == "maps/x.map:3: expected 'height N', got 'heigth 12'"
    assert (e.path, e.line, e.message) == ("maps/x.map", 3, "expected 'height N', got 'heigth 12'")
    assert isinstance(e, ValueError)
    assert str(MapFormatError("m.yaml", "missing key 'image'")) == "m.yaml: missing key 'image'"


def test_pickles() -> None:
    e = pickle.loads(pickle.dumps(MapFormatError("m.map", "bad", 2)))
    assert (str(e), e.path, e.line, e.message) == ("m.map:2: bad", "m.map", 2, "bad")
