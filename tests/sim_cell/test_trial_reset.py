"""Every grasp trial starts from the settled object: its base and, for an articulated one, every link."""

from __future__ import annotations

import numpy as np
import pytest

from sim_cell._pybullet import pb
from sim_cell.grasp_trial import GraspTrialCell, TrialConfig
from sim_cell.interface import TopGrasp


def _link_positions(cell: GraspTrialCell) -> np.ndarray:
    """World positions (m) of the object's base and every link, (1 + links, 3)."""
    c, body = cell._c, cell.object
    base = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0]
    links = [pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=c)[0]
             for j in range(pb.getNumJoints(body, physicsClientId=c))]
    return np.array([base, *links])


def _grasp_across_middle_link(cell: GraspTrialCell) -> TopGrasp:
    """The jaws across the chain's middle link, as the planner would pick one on the cable's pixels."""
    c = cell._c
    link = pb.getNumJoints(cell.object, physicsClientId=c) // 2
    pos, orn = pb.getLinkState(cell.object, link, physicsClientId=c)[:2]
    yaw = pb.getEulerFromQuaternion(orn)[2]
    _, hi = cell.aabb()
    return TopGrasp(pos[0], pos[1], hi[2] - 0.001, yaw + np.pi / 2)


@pytest.mark.parametrize("name", ["shape-cable-0", "shape-tongs-0"])
def test_a_trial_leaves_no_trace_on_an_articulated_object(name: str) -> None:
    with GraspTrialCell(TrialConfig(object=name, seed=0)) as cell:
        c = cell._c
        settled = _link_positions(cell)
        before, _ = cell.overhead()
        joints = range(pb.getNumJoints(cell.object, physicsClientId=c))
        angles = np.array([pb.getJointState(cell.object, j, physicsClientId=c)[0] for j in joints])
        cell.try_grasp("parallel", _grasp_across_middle_link(cell), hold_s=0.5)
        # The trial bends the chain, not only shifts it: a base-only restore would leave links millimetres off.
        bent = np.abs([pb.getJointState(cell.object, j, physicsClientId=c)[0] for j in joints] - angles).max()
        moved = np.linalg.norm(_link_positions(cell) - settled, axis=1).max()
        assert bent > 0.01 and moved > 0.001, f"the trial should move the links: {bent:.3f} rad, {moved * 1e3:.2f} mm"
        after, _ = cell.overhead()  # restores
        error = np.linalg.norm(_link_positions(cell) - settled, axis=1).max()
        speeds = [pb.getJointState(cell.object, j, physicsClientId=c)[1] for j in joints]
        base_v, base_w = pb.getBaseVelocity(cell.object, physicsClientId=c)
    assert error < 1e-4, f"a link is {error * 1e3:.3f} mm from where it settled"
    assert not any(speeds) and not any(base_v) and not any(base_w)  # at rest
    differ = np.count_nonzero(np.any(after.rgb != before.rgb, axis=-1))
    assert differ <= 2, f"{differ} pixels of the overhead image changed"
    assert np.abs(after.depth - before.depth).max() < 1e-4


@pytest.mark.parametrize("name", ["random_urdfs/612/612.urdf", "shape-cable-0"])
def test_a_dropping_cell_rests_the_object_as_the_trial_cell_does_so_their_overhead_frames_agree(name: str) -> None:
    """The planner's evaluation through the one loop is compared pose by pose with the reports made in the trial
    cell: the same seed must give the same resting object, every link, and so the same overhead depth image."""
    from sim_cell.world import CellConfig, SimCell

    with GraspTrialCell(TrialConfig(object=name, seed=10_003)) as trial:
        want = _link_positions(trial)
        trial_depth = trial.overhead()[0].depth
    with SimCell(CellConfig(gripper="jamming", object=name, seed=10_003, object_drop=True,
                            object_xy_m=(0.55, 0.0))) as cell:
        c, body = cell._client, cell._object
        base = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0]
        links = [pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=c)[0]
                 for j in range(pb.getNumJoints(body, physicsClientId=c))]
        got = np.array([base, *links]) - np.array([0.55, 0.0, 0.0])
        cell_depth = cell.observe(wrist=False, overhead=True).overhead.depth
    assert np.abs(got - want).max() < 5e-4  # every link within half a millimetre, after the cell's own settling
    on_object = trial_depth < np.median(trial_depth) - 0.003
    assert on_object.sum() > 20  # the object is in view
    same = np.abs(cell_depth - trial_depth)[on_object] < 1e-3  # a pixel on an edge may flip between the two
    assert same.mean() > 0.98
