"""Per-key accounting from sequence numbers (services/recorder/accounting.py)."""

from __future__ import annotations

from services.recorder.accounting import KeyStats


def test_a_gapless_sequence() -> None:
    s = KeyStats()
    for q in (1, 2, 3):
        s.add(q)
    assert (s.count, s.missing, s.restarts, s.gaps) == (3, 0, 0, [])
    assert s.summary() == {
        "count": "3",
        "missing": "0",
        "restarts": "0",
        "first_seq": "1",
        "last_seq": "3",
        "gaps": "",
    }


def test_jumps_are_gaps_and_a_sequence_going_back_is_a_restart() -> None:
    s = KeyStats()
    for q in (1, 2, 5, 6, 8, 1, 2):
        s.add(q)
    assert s.count == 7
    assert s.missing == 3  # 3, 4 and 7
    assert s.gaps == [(3, 4), (7, 7)]
    assert s.restarts == 1
    assert s.summary()["gaps"] == "3-4,7"


def test_the_summary_caps_the_gaps_it_lists() -> None:
    s = KeyStats()
    for q in range(1, 60, 2):  # every other number
        s.add(q)
    assert s.missing == 29
    text = s.summary(max_gaps=3)["gaps"]
    assert text == "2,4,6,+26 more"
