"""The jamming pin bed and the parallel jaws, in real PyBullet trials."""

from __future__ import annotations

import numpy as np
import pytest

from sim_cell._pybullet import pb
from sim_cell.grasp_trial import GraspTrialCell, JammingTrialHead, ParallelTrialHead, TrialConfig
from sim_cell.interface import TopGrasp

BAR_URDF = """<robot name="bar"><link name="bar"><inertial><mass value="0.12"/>
<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
<visual><geometry><box size="0.2 0.025 0.025"/></geometry></visual>
<collision><geometry><box size="0.2 0.025 0.025"/></geometry></collision></link></robot>"""


def _centre_grasp(cell: GraspTrialCell, along_m: float = 0.0, turn: float = 0.0) -> TopGrasp:
    lo, hi = cell.aabb()
    yaw = pb.getEulerFromQuaternion(cell._settled[1])[2]
    c = (lo + hi) / 2
    return TopGrasp(c[0] + along_m * np.cos(yaw), c[1] + along_m * np.sin(yaw), hi[2] - 0.001, yaw + turn)


def test_jamming_presses_about_25_n_and_holds_a_small_brick():
    with GraspTrialCell(TrialConfig(object="shape-brick-1", seed=0)) as cell:
        out = cell.try_grasp("jamming", _centre_grasp(cell), hold_s=2.0)
    assert out.held and out.held_s == pytest.approx(2.0, abs=0.01)
    assert 20.0 <= out.press_n <= 26.0  # the seed's footnote: about 25 N for a cube half the head's size


@pytest.fixture
def bar(tmp_path):
    path = tmp_path / "bar.urdf"
    path.write_text(BAR_URDF)
    return str(path)


def test_jamming_holds_a_bar_at_its_centre_and_drops_it_off_centre(bar):
    with GraspTrialCell(TrialConfig(object=bar, seed=0)) as cell:
        centred = cell.try_grasp("jamming", _centre_grasp(cell), hold_s=2.0)
        off = cell.try_grasp("jamming", _centre_grasp(cell, along_m=0.05), hold_s=2.0)
    assert centred.held
    assert not off.held  # the weight's torque about the grasp peels the bed off


def test_jamming_head_is_split_into_rows_that_do_not_touch_each_other():
    with GraspTrialCell(TrialConfig(object="shape-brick-1", seed=0)) as cell:
        head = JammingTrialHead(cell._c)
        grasp = _centre_grasp(cell)
        head.build(((grasp.x_m, grasp.y_m, head.bottom_z(grasp)), (0, 0, 0, 1)), grasp)
        for _ in range(60):
            cell.step(head)
        rows = head.head.rows
        assert len(rows) == 9
        assert all(pb.getNumJoints(b, physicsClientId=cell._c) == 18 for b in rows)  # <= 128 DOF each
        touching = [pb.getContactPoints(bodyA=a, bodyB=b, physicsClientId=cell._c) for a in rows for b in rows if a < b]
        assert not any(touching)
        assert head.contacts(cell.object) > 0 and head.press_n() > 20.0  # they do meet the object and the table
        head.remove()


def test_parallel_jaws_hold_a_brick_across_and_press_under_their_limit():
    with GraspTrialCell(TrialConfig(object="shape-brick-1", seed=0)) as cell:
        head = ParallelTrialHead(cell._c)
        out = head.run(cell, _centre_grasp(cell), hold_s=1.0)
        efforts = [abs(s[3]) for s in pb.getJointStates(head.head.body, [0, 1], physicsClientId=cell._c)]
        head.remove()
        cell._restore()
        wrong = cell.try_grasp("parallel", _centre_grasp(cell, along_m=0.06), hold_s=1.0)
    assert out.held
    assert max(efforts) <= head.head.design.grip_force_n + 1e-6
    assert not wrong.held  # beside the brick, the jaws close on air


@pytest.mark.slow  # among the default run's longest (33 to 53 s beside an evaluation): CI's slow step runs it
def test_charger_is_held_by_its_plug_and_not_by_its_cable():
    """The seed's charger: gripped at the plug it comes up with its cable hanging; gripped on the cable
    far from the plug, the cable comes up and the plug stays on the table: not a grasp."""
    with GraspTrialCell(TrialConfig(object="shape-cable-1", seed=0)) as cell:
        c = cell._c
        plug = np.array(cell._settled[0])
        yaw = pb.getEulerFromQuaternion(cell._settled[1])[2]
        links = pb.getNumJoints(cell.object, physicsClientId=c)
        far = np.array(pb.getLinkState(cell.object, links - 3, physicsClientId=c)[0])
        assert np.linalg.norm(far[:2] - plug[:2]) > 0.12
        at_plug = cell.try_grasp("jamming", TopGrasp(plug[0], plug[1], 0.024, yaw), hold_s=1.0)
        on_cable = cell.try_grasp("jamming", TopGrasp(far[0], far[1], 0.008, yaw), hold_s=1.0)
    assert at_plug.held
    assert not on_cable.lifted


@pytest.mark.parametrize(("gripper", "slide_m"), [("jamming", 0.025), ("jamming", 0.044), ("parallel", 0.04)])
def test_a_head_on_the_arm_never_touches_the_arm_that_carries_it(gripper: str, slide_m: float) -> None:
    """Every pin of the bed pushed up (as over a tall object), or the jaws closed, meets nothing of the arm: pins
    pushed up 23 mm pressed on the wrist link, read on the wrist sensor as a load still hanging on a bed that had
    lost its object."""
    import dataclasses

    from app.run.scenario import load_scenario, scenario_path
    from sim_cell.world import SimCell

    scenario = load_scenario(scenario_path("pick-top"))
    with SimCell(dataclasses.replace(scenario.cell, gripper=gripper, object="test-flat-20")) as cell:
        model, c = cell.gripper_model, cell._client
        bodies = model.bodies() if hasattr(model, "bodies") else []
        assert bodies
        for body in bodies:
            for j in range(pb.getNumJoints(body, physicsClientId=c)):
                info = pb.getJointInfo(body, j, physicsClientId=c)
                if info[2] == pb.JOINT_PRISMATIC and (gripper == "parallel" or info[13][2] == 1.0):  # the pins' sliders
                    pb.resetJointState(body, j, slide_m, physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        touching = [p for body in bodies for p in pb.getContactPoints(bodyA=body, bodyB=cell._robot, physicsClientId=c)]
        assert touching == []
