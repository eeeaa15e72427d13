"""Contact, slip and drop from the rigid heads' own signals: the jaws' drive and encoders, the bed's wrist sensor."""

from __future__ import annotations

import dataclasses

import numpy as np

from perception.force.heads import JawEffortPipeline, WristForcePipeline
from sim_cell.interface import HeadReading, Observation, Pose

DT = 1 / 60


def _obs(t: float, head: HeadReading) -> Observation:
    return Observation(t, np.zeros(7), np.zeros(7), Pose((0, 0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), 0.0, None,
                       None, None, 0.0, Pose((0, 0, 0)), head=head)


def _jaws(pipe: JawEffortPipeline, t: float, effort: float, opening: float, speed: float, command: float = 1.0):  # noqa: ANN202
    return pipe.update(_obs(t, HeadReading(effort_n=effort, opening_m=opening, speed_m_s=speed)), command)


def _close_freely(pipe: JawEffortPipeline, t: float) -> float:
    """Five ticks of the jaws closing on nothing yet (little effort, moving); the time after them."""
    for _ in range(5):
        t += DT
        _jaws(pipe, t, 0.05, 0.06, 0.05)
    return t


def test_the_jaws_touch_when_their_drive_stalls_on_the_object_not_before() -> None:
    pipe = JawEffortPipeline()
    t = 0.0
    assert not _jaws(pipe, t, 1.0, 0.085, 0.0).contact  # at rest before closing: a stall, but not on anything
    for _ in range(20):  # closing freely: little effort
        t += DT
        assert not _jaws(pipe, t, 0.05, 0.085 - 0.05 * t, 0.05).contact
    for _ in range(10):  # stalled on a 4 cm object at the touch force
        t += DT
        est = _jaws(pipe, t, 1.0, 0.04, 0.0)
    assert est.contact and abs(est.value_n - 1.0) < 0.1


def test_the_jaws_closing_on_nothing_is_no_contact_and_a_drop_ends_it() -> None:
    pipe = JawEffortPipeline()
    t = 0.0
    t = _close_freely(pipe, t)
    for _ in range(10):  # closed to their stop: a stall with effort, but nothing between them
        t += DT
        assert not _jaws(pipe, t, 1.0, 0.001, 0.0).contact
    pipe = JawEffortPipeline()
    t = _close_freely(pipe, t)
    held = []
    for _ in range(10):  # stalled on the object at 5 N
        t += DT
        held.append(_jaws(pipe, t, 5.0, 0.04, 0.0).contact)
    assert all(held[3:])  # once the smoothed effort is up
    t += DT
    assert not _jaws(pipe, t, 5.0, 0.002, 0.05).contact  # the object fell out: the jaws close on nothing


def test_the_jaws_closing_past_their_settled_span_is_a_slip() -> None:
    pipe = JawEffortPipeline()
    t = 0.0
    t = _close_freely(pipe, t)
    slips = []
    for k in range(60):  # held at 4 cm for a second, then the span shrinks by 3 mm (the object rolled in the jaws)
        t += DT
        slips.append(_jaws(pipe, t, 5.0, 0.04 if k < 40 else 0.037, 0.0).slip)
    assert not any(slips[:40]) and any(slips[40:])


def _bed(pipe: WristForcePipeline, t: float, force: float, command: float) -> object:
    return pipe.update(_obs(t, HeadReading(wrist_force_n=force)), command)


def test_the_bed_touches_when_it_presses_and_holds_while_the_load_hangs_on_it() -> None:
    pipe = WristForcePipeline()
    t = 0.0
    for _ in range(10):
        t += DT
        assert not _bed(pipe, t, 0.0, 0.0).contact  # in free air
    for _ in range(10):
        t += DT
        est = _bed(pipe, t, 12.0, 0.0)  # pressing on the object
    assert est.contact and est.value_n > 10.0
    for _ in range(60):  # jammed and lifted: 2 N hangs on it
        t += DT
        est = _bed(pipe, t, -2.0, 1600.0)
    assert est.contact and est.value_n < -1.5


def test_the_bed_sees_a_drop_when_the_hanging_load_goes() -> None:
    pipe = WristForcePipeline()
    t = 0.0
    for _ in range(60):
        t += DT
        _bed(pipe, t, -2.0, 1600.0)
    contact = []
    for _ in range(60):  # the object is gone: nothing hangs on the bed any more
        t += DT
        contact.append(_bed(pipe, t, 0.0, 1600.0).contact)
    assert contact[0] and not contact[-1]  # held over for its holdover, then lost


def test_the_bed_tells_its_own_inertia_from_a_load_as_the_arm_lifts_it() -> None:
    """An empty jammed bed of 0.94 kg lifted by a jerk-limited move reads -M a on its wrist sensor, as much as a
    hanging 80 g object: with the arm's acceleration (the tool's height from the encoders) taken out it is no load,
    and the contact goes after its holdover; a real load through the same move stays in contact."""
    mass = 0.94

    def lift(load_n: float) -> list[bool]:
        pipe, contact = WristForcePipeline(head_mass_kg=mass), []
        for k in range(120):  # up 15 cm in 1 s with a smooth acceleration profile, then 1 s at rest
            t = k * DT
            z = 0.15 * (t - np.sin(2 * np.pi * t) / (2 * np.pi)) if t < 1 else 0.15
            acc = 0.15 * 2 * np.pi * np.sin(2 * np.pi * t) if t < 1 else 0.0
            obs = _obs(t, HeadReading(wrist_force_n=-load_n - (mass + load_n / 9.81) * acc))
            obs = dataclasses.replace(obs, tcp_pose=Pose((0.5, 0.0, 0.1 + z)))
            contact.append(pipe.update(obs, 1600.0).contact)
        return contact

    assert 0.15 * 2 * np.pi * mass > 0.8  # uncompensated, the inertia would read as an 80 g load at its peak
    assert not any(lift(0.0)[60:])  # empty: gone after its holdover (0.5 s), never seen again through the lift
    assert all(lift(0.8)[5:])  # 80 g hanging on it: held throughout


def test_the_bed_sees_a_slip_when_the_hanging_load_falls_by_a_share() -> None:
    pipe = WristForcePipeline()
    t, slips = 0.0, []
    for k in range(90):  # 3 N, then 1.5 N: part of the object let go
        t += DT
        slips.append(_bed(pipe, t, -3.0 if k < 60 else -1.5, 1600.0).slip)
    assert not any(slips[10:60]) and any(slips[60:])
    pipe = WristForcePipeline()
    for k in range(90):  # a light object's 0.6 N, read as 0.3 N while the arm speeds up: its inertia, no slip
        t += DT
        assert not _bed(pipe, t, -0.6 if k < 60 else -0.3, 1600.0).slip


def test_a_rising_squeeze_closing_the_span_is_no_slip() -> None:
    pipe = JawEffortPipeline()
    t = 0.0
    t = _close_freely(pipe, t)
    slips = []
    for k in range(60):  # the squeeze ramps from 1 to 16 N over a second, seating the object 3 mm deeper
        t += DT
        command = 1.0 + 0.25 * k
        slips.append(_jaws(pipe, t, command, 0.04 - 0.00005 * k, 0.0, command=command).slip)
    assert not any(slips)


def test_the_open_jaws_pushed_from_below_is_a_bump_and_a_grip_is_not() -> None:
    pipe = JawEffortPipeline()
    t = 0.0
    for _ in range(10):  # descending, open: the wrist sensor reads only the head's inertia
        t += DT
        est = pipe.update(_obs(t, HeadReading(effort_n=0.0, opening_m=0.085, speed_m_s=0.0, wrist_force_n=0.8)), 0.0)
        assert not est.bump
    for _ in range(10):  # the plates come down on the object
        t += DT
        est = pipe.update(_obs(t, HeadReading(effort_n=0.0, opening_m=0.085, speed_m_s=0.0, wrist_force_n=12.0)), 0.0)
    assert est.bump
    pipe = JawEffortPipeline()
    for _ in range(10):  # closing on an object that the squeeze presses into the table: no bump while gripping
        t += DT
        est = pipe.update(_obs(t, HeadReading(effort_n=0.05, opening_m=0.06, speed_m_s=0.05, wrist_force_n=8.0)), 1.0)
        assert not est.bump
