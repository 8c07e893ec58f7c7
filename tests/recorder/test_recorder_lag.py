"""The recorder is never silently behind: its lag is in diagnostics, crossing 250 ms is an event
and a degraded state, and coming back under half of it clears both."""

from __future__ import annotations

from services.recorder.config import RecorderConfig
from services.recorder.service import BEHIND_S, RecorderService
from shared import msgs


def test_falling_behind_and_catching_up_are_said() -> None:
    rec = RecorderService(None, RecorderConfig(), verbose=False)
    rec.state = "active"
    rec.note_lag(int(0.05e9))
    assert rec.state == "active" and rec.events_emitted == []
    rec.note_lag(int((BEHIND_S + 0.05) * 1e9))
    assert rec.state == "degraded" and rec.counters["behind"] == 1
    kind, text, _ = rec.events_emitted[-1]
    assert kind == msgs.EventType.EVENT_FAULT and text == "recorder 300 ms behind its input"
    rec.note_lag(int(0.2e9))  # still over half the threshold: no flapping
    assert rec.state == "degraded" and len(rec.events_emitted) == 1
    rec.note_lag(int(0.01e9))
    assert rec.state == "active" and rec.events_emitted[-1][1] == "recorder caught up"
    c = rec.extra_counters()
    assert c["lag_peak_ms"] == 300 and c["lag_ms"] == 10  # the peak of this diagnostics period ...
    assert rec.extra_counters()["lag_peak_ms"] == 10  # ... then the next one starts afresh
