"""Ruckig moves stay within their velocity, acceleration and jerk limits."""

from __future__ import annotations

import numpy as np

from controllers.motion import JointMove, MotionLimits, Setpoint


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


def test_every_move_of_the_default_run_within_limits() -> None:
    # The default scenario's state machine, driven tick by tick so its moves can be read back.
    from app.scenario import DEFAULT_SCENARIO, load_scenario
    from controllers.grasp import GraspStateMachine
    from perception.force import make_force_source
    from sim_cell.world import SimCell

    scenario = load_scenario(DEFAULT_SCENARIO)
    with SimCell(scenario.cell) as cell:
        obs = cell.observe(False, False)
        fsm = GraspStateMachine(cell, scenario.grasp, obs)
        source = make_force_source("oracle", 0, "origami3", cell.object)
        while fsm.state.value not in ("done", "failed"):
            command = fsm.tick(obs, source.update(obs))
            cell.act(command)
            cell.step()
            obs = cell.observe(False, False)
    assert fsm.state.value == "done", fsm.failure_reason
    assert len(fsm.moves) == 7  # approach, descend, lift, transport, place, the slow set-down, retreat
    for move in fsm.moves:
        _check_within_limits(move)
