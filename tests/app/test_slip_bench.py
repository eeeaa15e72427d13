"""`gripcell bench slip`'s counting: slips induced against seen, and what a false alarm is."""

from __future__ import annotations

from app.run.slip_bench import markdown, summary


def _run(pull_n: float, induced: bool, seen: bool, slips: int, really: bool, outcome: str = "success") -> dict:
    return {"gripper": "jamming", "pull_n": pull_n, "induced": induced, "seen": seen, "answered": seen, "slips": slips,
            "lost_seen": False, "really_slipped": really, "outcome": outcome}


def test_a_quiet_run_that_let_its_object_slip_is_not_a_false_alarm() -> None:
    runs = [_run(40.0, True, True, 1, True), _run(40.0, False, False, 0, False),
            _run(0.0, False, False, 1, True, "failure"),  # the grip gave by itself, and the report said so
            _run(0.0, False, False, 2, False),  # a report with the object still: the false alarm
            _run(0.0, False, False, 0, False),
            _run(0.0, False, False, 0, True)]  # sank in the grip with nothing reported: a miss
    s = summary(runs)["jamming"]
    assert (s["pulls_asked"], s["slips_induced"], s["slips_seen"]) == (2, 1, 1)
    assert (s["quiet_runs"], s["quiet_slipped"], s["quiet_reporting"], s["false_alarms"], s["quiet_missed"]) == \
        (4, 2, 2, 1, 1)
    row = markdown(summary(runs), "header").splitlines()[-1]
    assert row.startswith("| jamming | 40 N | 2 | 1 | 1 |") and "| 4 | 2 | 2 | 1 | 1 |" in row
