"""The heads' own sensors, in real PyBullet worlds: jaw effort, opening and speed; the bed's vacuum and wrist force."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from sim_cell._pybullet import pb
from sim_cell.grippers.jamming import JammingDesign, JammingHead
from sim_cell.grippers.parallel import ParallelJawDesign, ParallelJawHead

G = 9.81
BOX_HALF_M = 0.02  # a 4 cm cube


@contextmanager
def _world() -> Iterator[int]:
    """A DIRECT client with gravity, the trial cell's solver settings and a table at z = 0."""
    c = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -G, physicsClientId=c)
        pb.setTimeStep(1.0 / 240.0, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=c)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(0.4, 0.4, 0.02), physicsClientId=c)
        pb.createMultiBody(0, col, -1, (0, 0, -0.02), physicsClientId=c)
        yield c
    finally:
        pb.disconnect(physicsClientId=c)


def _box(c: int, half: tuple[float, float, float], mass_kg: float) -> int:
    """A rigid box resting on the table at the origin."""
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
    body = pb.createMultiBody(mass_kg, col, -1, (0, 0, half[2]), physicsClientId=c)
    pb.changeDynamics(body, -1, lateralFriction=0.6, frictionAnchor=True, physicsClientId=c)
    return body


def _steps(c: int, n: int) -> None:
    for _ in range(n):
        pb.stepSimulation(physicsClientId=c)


# ----- parallel jaws ----------------------------------------------------------------------
def _jaws_around_box(c: int) -> tuple[ParallelJawHead, int]:
    box = _box(c, (BOX_HALF_M,) * 3, 0.1)
    d = ParallelJawDesign()
    head = ParallelJawHead(d, pb, c)
    head.build(((0, 0, d.reach_m + 0.015), (0, 0, 0, 1)))  # plates' lower edge 5 mm above the table
    _steps(c, 60)
    return head, box


def _jaw_contact_n(c: int, head: ParallelJawHead, box: int, jaw: int) -> float:
    # truth: the contact solver's normal force between one plate and the box
    return sum(p[9] for p in pb.getContactPoints(bodyA=head.body, bodyB=box, linkIndexA=jaw, physicsClientId=c))


def test_jaw_effort_tracks_the_commanded_squeeze_on_a_box():
    with _world() as c:
        head, box = _jaws_around_box(c)
        for force_n in (3.0, 10.0):
            head.open()
            _steps(c, 120)
            head.command_force(force_n)
            _steps(c, 240)  # 2.3 cm of travel per jaw at 5 cm/s, then squeezing
            reading = head.read()
            assert reading.effort_n == pytest.approx(force_n, rel=0.15)
            assert reading.effort_n == pytest.approx(_jaw_contact_n(c, head, box, 0), rel=0.15)
            assert reading.opening_m == pytest.approx(2 * BOX_HALF_M, abs=5e-4)
            assert abs(reading.speed_m_s) < 1e-3  # at rest on the box


def test_jaw_effort_stays_at_the_drive_limit_when_commanded_above_it():
    with _world() as c:
        head, box = _jaws_around_box(c)
        limit_n = head.design.grip_force_n
        head.command_force(3 * limit_n)
        peak_n = 0.0
        for _ in range(240):
            _steps(c, 1)
            peak_n = max(peak_n, head.read().effort_n)
        sensor_slack_n = 4 * head.design.effort_noise_n + head.design.effort_resolution_n
        assert peak_n <= limit_n + sensor_slack_n
        assert head.read().effort_n == pytest.approx(limit_n, rel=0.05)  # it does squeeze with the whole limit
        assert _jaw_contact_n(c, head, box, 1) <= limit_n * 1.02


def test_free_closing_reads_near_zero_effort_at_the_closing_speed():
    with _world() as c:
        d = ParallelJawDesign()
        head = ParallelJawHead(d, pb, c)
        head.build(((0, 0, d.reach_m + 0.05), (0, 0, 0, 1)))  # in free air
        _steps(c, 30)
        head.close()
        _steps(c, 5)
        readings = []
        for _ in range(60):  # 0.25 s: 12.5 mm per jaw, short of the 42.5 mm to the middle
            _steps(c, 1)
            readings.append(head.read())
        assert max(r.effort_n for r in readings) < 1.0
        assert np.mean([r.speed_m_s for r in readings]) == pytest.approx(d.close_speed_m_s, rel=0.05)
        assert readings[-1].opening_m < readings[0].opening_m - 0.02


# ----- jamming bed ------------------------------------------------------------------------
def _move(c: int, head: JammingHead, obj: int, z_to: float, steps: int) -> None:
    """Drive a free bed straight up or down to head height `z_to` (m) in `steps` physics steps, sucking on `obj`."""
    z0 = pb.getBasePositionAndOrientation(head.rows[0], physicsClientId=c)[0][2]
    for z in np.linspace(z0, z_to, steps):
        head.move_to(((0, 0, z), (0, 0, 0, 1)))
        head.apply_suction(obj)
        pb.stepSimulation(physicsClientId=c)


def _suck_steps(c: int, head: JammingHead, obj: int, n: int) -> None:
    for _ in range(n):
        head.apply_suction(obj)
        pb.stepSimulation(physicsClientId=c)


def test_vacuum_lags_its_setpoint_settles_and_vents_on_soften():
    with _world() as c:
        d = JammingDesign()
        far_box = _box(c, (0.01, 0.01, 0.01), 0.05)  # something for apply_suction to suck on, far from the bed
        pb.resetBasePositionAndOrientation(far_box, (0.3, 0.3, 0.01), (0, 0, 0, 1), physicsClientId=c)
        head = JammingHead(d, pb, c)
        head.build(((0, 0, 0.3), (0, 0, 0, 1)))
        dt_s = 1.0 / 240.0
        setpoint_pa = 0.8 * d.seal_vacuum_pa
        head.jam(setpoint_pa, tau_s=d.vacuum_tau_s)
        assert head.vacuum_pa == 0.0  # nothing yet: the pump has not pulled
        tau_steps = round(d.vacuum_tau_s / dt_s)
        _suck_steps(c, head, far_box, tau_steps)
        assert head.vacuum_pa == pytest.approx(setpoint_pa * (1 - np.exp(-tau_steps * dt_s / d.vacuum_tau_s)), rel=1e-6)
        assert 0.55 * setpoint_pa < head.vacuum_pa < 0.7 * setpoint_pa
        _suck_steps(c, head, far_box, 240)  # 12 lags
        assert head.vacuum_pa == pytest.approx(setpoint_pa, rel=1e-3)
        gauge = [head.read_vacuum_pa() for _ in range(400)]
        assert np.mean(gauge) == pytest.approx(setpoint_pa, abs=4 * d.vacuum_noise_pa / np.sqrt(400))
        assert np.std(gauge) == pytest.approx(d.vacuum_noise_pa, rel=0.2)
        head.soften()
        _suck_steps(c, head, far_box, 1)
        assert head.vacuum_pa == 0.0 and head.sealed_pins == 0
        assert abs(np.mean([head.read_vacuum_pa() for _ in range(400)])) < 4 * d.vacuum_noise_pa / np.sqrt(400)
        head.jam()  # the trial cell's call: the design's vacuum at once
        assert head.vacuum_pa == d.seal_vacuum_pa


def _plate_hold(vacuum_fraction: float) -> tuple[float, int, float, float]:
    """Press the bed flat on a wide 6 mm plate (no side to squeeze), jam at a share of the design's vacuum, lift 3 cm.

    Returns the plate's height (m), the sealed pins, the suction per pin the plate's balance implies (N) and the
    head's vacuum (Pa)."""
    with _world() as c:
        half, mass_kg = (0.06, 0.06, 0.003), 0.2
        plate = _box(c, half, mass_kg)
        d = JammingDesign()
        head = JammingHead(d, pb, c)
        z_low = 2 * half[2] + d.pin_span_m - 0.004  # every pin pushed up 4 mm
        head.build(((0, 0, z_low + 0.01), (0, 0, 0, 1)))
        _move(c, head, plate, z_low, 24)
        _suck_steps(c, head, plate, 24)
        head.jam(vacuum_fraction * d.seal_vacuum_pa)
        _suck_steps(c, head, plate, 24)
        _move(c, head, plate, z_low + 0.03, 72)
        _suck_steps(c, head, plate, 48)
        # truth: the pins' push down on the plate; held still, suction = weight + that push
        push_down_n = -sum(p[7][2] * p[9] for p in pb.getContactPoints(bodyA=plate, physicsClientId=c) if p[2] in head.rows)
        sealed = head.sealed_pins
        per_pin_n = (mass_kg * G + push_down_n) / sealed if sealed else 0.0
        z = pb.getBasePositionAndOrientation(plate, physicsClientId=c)[0][2]
        return z, sealed, per_pin_n, head.vacuum_pa


def test_suction_per_sealed_pin_is_the_vacuum_over_its_patch_and_lifts_a_plate_only_when_enough():
    d = JammingDesign()
    assert d.suction_force_n == 0.12  # the settled vacuum pulls as the bed's old per-pin constant did
    for fraction in (1.0, 0.5):
        z, sealed, per_pin_n, vacuum_pa = _plate_hold(fraction)
        assert z > 0.025  # lifted by suction alone: 49 pins (7 x 7 interior) pull 5.9 N at full vacuum
        assert sealed == (d.pins - 2) ** 2
        assert per_pin_n == pytest.approx(vacuum_pa * d.pitch_m**2, rel=0.03)
    z, sealed, _, _ = _plate_hold(0.25)  # 49 x 0.03 N < the plate's 1.96 N
    assert z < 0.01 and sealed == 0


def _mount_n(c: int, head: JammingHead) -> float:
    """What the bed's rows pass on to what carries them (N, world z), as the arm's wrist sensor sums it."""
    return sum(pb.getConstraintState(cid, physicsClientId=c)[2] for cid in head.constraints)


def test_a_plate_held_by_suction_alone_hangs_its_weight_on_the_mount():
    """The suction pulls the membrane down as hard as it pulls the plate up: what carries the bed feels the plate's
    weight, hanging. Without the reaction the plate, sucked up into the pins, pushed the bed up by the suction less
    its weight (+3.9 N here), and the loop took a lifted object for a lost one."""
    with _world() as c:
        half, mass_kg = (0.06, 0.06, 0.003), 0.2
        plate = _box(c, half, mass_kg)
        d = JammingDesign()
        head = JammingHead(d, pb, c)
        z_low = 2 * half[2] + d.pin_span_m - 0.004
        head.build(((0, 0, z_low + 0.05), (0, 0, 0, 1)))
        _suck_steps(c, head, plate, 48)
        free_n = _mount_n(c, head)  # hanging in free air: the tare
        _move(c, head, plate, z_low, 24)
        _suck_steps(c, head, plate, 24)
        press_n = _mount_n(c, head) - free_n  # the pins' springs on the plate push the bed up
        head.jam()
        _suck_steps(c, head, plate, 24)
        _move(c, head, plate, z_low + 0.03, 72)
        _suck_steps(c, head, plate, 48)
        assert pb.getBasePositionAndOrientation(plate, physicsClientId=c)[0][2] > 0.025  # lifted by suction
        held_n = _mount_n(c, head) - free_n
    assert np.sign(held_n) == -np.sign(press_n)  # hanging, not pressing
    assert abs(held_n) == pytest.approx(mass_kg * G, rel=0.1)


def test_wrist_force_rises_with_the_press_and_is_near_zero_in_free_air():
    with _world() as c:
        box = _box(c, (BOX_HALF_M,) * 3, 0.1)
        d = JammingDesign()
        head = JammingHead(d, pb, c)
        top_m = 2 * BOX_HALF_M
        z_touch = top_m + d.pin_span_m
        head.build(((0, 0, z_touch + 0.01), (0, 0, 0, 1)))
        _suck_steps(c, head, box, 30)
        free_air = [head.wrist_force_n() for _ in range(50)]
        assert abs(np.mean(free_air)) < 0.1 and max(map(abs, free_air)) < 0.5
        _move(c, head, box, z_touch - 0.01, 48)  # 1 cm into the box: the 25 pins over its top
        _suck_steps(c, head, box, 24)
        on_top_n = head.wrist_force_n()
        z_low = max(d.pin_span_m - 0.006, top_m - d.travel_m + d.pin_span_m + 0.002)  # as the trial cell goes down
        _move(c, head, box, z_low, 120)
        _suck_steps(c, head, box, 48)
        deep_n = head.wrist_force_n()
        press_n = head.press_force_n()
        assert 5.0 < on_top_n < deep_n
        assert deep_n == pytest.approx(press_n, rel=0.15)  # every pin on its spring: the springs' sum
        pin_weight_n = press_n / d.soft_force_n * d.pin_mass_kg * G  # which the object also carries
        assert deep_n == pytest.approx(press_n + pin_weight_n, abs=4 * d.ft_noise_n + 0.2)
