"""Ruckig moves stay within their velocity, acceleration and jerk limits."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.motion import JointMove, MotionLimits, Setpoint, executed_limits


def _check_within_limits(move: JointMove) -> None:
    lim, dt = move.limits, move.dt_s
    qd = np.array([s.qd for s in move.history])
    qdd = np.array([s.qdd for s in move.history])
    q = np.array([s.q for s in move.history])
    tol = 1.0 + 1e-6
    assert np.abs(qd).max() <= lim.velocity_rad_s * tol
    assert np.abs(qdd).max() <= lim.acceleration_rad_s2 * tol
    jerk = np.abs(np.diff(qdd, axis=0)) / dt
    assert jerk.max() <= lim.jerk_rad_s3 * tol
    # Positions are consistent with the velocities Ruckig reports (no jumps).
    assert np.abs(np.diff(q, axis=0)).max() <= lim.velocity_rad_s * dt * tol


def test_single_move_reaches_target_within_limits() -> None:
    rng = np.random.default_rng(0)
    start = Setpoint(rng.uniform(-1, 1, 7), np.zeros(7), np.zeros(7))
    target = rng.uniform(-1, 1, 7)
    move = JointMove(start, target, MotionLimits(), 1 / 60)
    for _ in range(2000):
        move.update()
        if move.finished:
            break
    assert move.finished
    assert np.allclose(move.history[-1].q, target, atol=1e-6)
    _check_within_limits(move)


def _run(move: JointMove, ticks: int = 2000) -> None:
    for _ in range(ticks):
        move.update()
        if move.finished:
            return
    raise AssertionError(f"move not finished after {ticks} ticks")


def _check_executed(q: np.ndarray, lim: MotionLimits, dt: float) -> None:
    """The path the arm was sent, by finite differences, within the limits on every setpoint."""
    v, a, j = executed_limits(q, dt)
    tol = 1.0 + 1e-6
    assert v <= lim.velocity_rad_s * tol
    assert a <= lim.acceleration_rad_s2 * tol
    assert j <= lim.jerk_rad_s3 * tol, f"executed jerk {j:.2f} rad/s^3"


def _check_brake(brake: JointMove) -> None:
    _run(brake)
    last = brake.history[-1]
    assert np.allclose(last.qd, 0.0, atol=1e-9) and np.allclose(last.qdd, 0.0, atol=1e-9)
    assert np.allclose(brake.target_q, last.q, atol=1e-9)  # it ends where it said it would
    after = brake.update()  # and stays there, at rest
    assert np.allclose(after.q, last.q, atol=1e-12) and not after.qd.any()
    _check_within_limits(brake)
    _check_executed(np.array([s.q for s in brake.history] + [after.q]), brake.limits, brake.dt_s)


def test_executed_limits_read_a_known_cubic() -> None:
    dt, jerk = 0.01, 4.0
    t = np.arange(50)[:, None] * dt
    q = np.hstack([jerk * t**3 / 6, -0.5 * t])  # constant jerk on one joint, constant velocity on the other
    v, a, j = executed_limits(q, dt)
    assert v == pytest.approx(max(jerk * t[-1, 0] ** 2 / 2, 0.5), rel=0.05)
    assert a == pytest.approx(jerk * t[-1, 0], rel=0.05)
    assert j == pytest.approx(jerk, rel=1e-6)
    assert executed_limits(q[:3], dt)[2] == 0.0  # too short for a third difference


def test_brake_from_full_speed_in_different_directions_per_joint() -> None:
    lim, dt = MotionLimits(), 1 / 60
    qd = lim.velocity_rad_s * np.array([1.0, -1.0, 0.5, -0.25, 0.0, 1.0, -1.0])
    start = Setpoint(np.linspace(-1, 1, 7), qd, np.zeros(7))
    brake = JointMove.brake(start, lim, dt)
    _check_brake(brake)
    travel = brake.target_q - start.q
    assert np.all(travel * qd >= 0) and travel[4] == pytest.approx(0.0, abs=1e-12)  # each joint runs on, then stops
    # Ruckig's shortest stop from 1.2 rad/s under 3 rad/s^2, 15 rad/s^3: 0.4 s of braking plus the jerk ramps.
    assert brake.duration_s == pytest.approx(lim.velocity_rad_s / lim.acceleration_rad_s2
                                             + lim.acceleration_rad_s2 / lim.jerk_rad_s3, rel=1e-6)


def test_brake_from_mid_acceleration_of_a_move() -> None:
    """As on a touchdown: a move is cut while it speeds up, and the brake takes over from its setpoint."""
    lim, dt = MotionLimits(), 1 / 60
    start = Setpoint(np.zeros(3), np.zeros(3), np.zeros(3))
    move = JointMove(start, np.array([1.5, -1.0, 0.4]), lim, dt)
    for _ in range(12):  # 0.2 s in: accelerating at the limit
        setpoint = move.update()
    assert np.abs(setpoint.qdd).max() > 0.8 * lim.acceleration_rad_s2 and np.abs(setpoint.qd).max() > 0.2
    brake = JointMove.brake(setpoint, lim, dt)
    _check_brake(brake)
    path = np.array([s.q for s in move.history] + [s.q for s in brake.history[1:]])
    _check_executed(path, lim, dt)  # no kink where the brake took over
    # What the state machine did before: zero the velocity in one tick and hold the position.
    held = np.vstack([path[: len(move.history)], np.repeat(path[len(move.history) - 1][None], 5, axis=0)])
    assert executed_limits(held, dt)[2] > lim.jerk_rad_s3


def test_brake_at_rest_stays_put() -> None:
    start = Setpoint(np.array([0.3, -0.2]), np.zeros(2), np.zeros(2))
    brake = JointMove.brake(start, MotionLimits(), 1 / 60)
    assert np.array_equal(brake.target_q, start.q)
    _check_brake(brake)


def test_every_move_of_the_default_run_within_limits() -> None:
    # The default scenario's state machine, driven tick by tick so its moves can be read back.
    from app.run.loop import _choose
    from app.run.scenario import DEFAULT_SCENARIO, load_scenario
    from controllers.grasp import GraspStateMachine
    from perception.force import make_pipeline
    from sim_cell.world import SimCell

    scenario = load_scenario(DEFAULT_SCENARIO)
    with SimCell(scenario.cell) as cell:
        choice = _choose(cell, scenario, "origami3", True)
        obs = cell.observe(False, False)
        fsm = GraspStateMachine(cell, scenario.grasp, obs, choice.plan)
        source = make_pipeline("oracle", 0, cell.gripper, cell.control_dt_s, scenario.perception, 4.0)
        command = None
        while fsm.state.value not in ("done", "failed"):
            command = fsm.tick(obs, source.update(obs, command.grip if command is not None else 0.0))
            cell.act(command)
            cell.step()
            obs = cell.observe(False, False)
    assert fsm.state.value == "done", fsm.failure_reason
    assert len(fsm.moves) == 7  # approach, descend, lift, transport, place, the slow set-down, retreat
    for move in fsm.moves:
        _check_within_limits(move)
