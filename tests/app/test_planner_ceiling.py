"""`gripcell probe planner`: more random grasps on the poses an evaluation found ungrippable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.planner.ceiling import ceiling_summary, probed
from tests.app.test_cli import _one_line_exit_2, gripcell
from tests.app.test_planner_eval import _pose


def test_a_probed_pose_turns_grippable_and_raises_the_margin_ceiling() -> None:
    # big: 4 poses, the centroid holds 1, the evaluation found the bed could grip 2; deformable: 2 poses, all grippable
    poses = [_pose("big", True, True, True, "jamming"), _pose("big", True, False, True, "jamming")]
    poses += [_pose("big", False, False, True, "parallel", jamming_grippable=False) for _ in range(2)]
    poses += [_pose("deformable", True, False, True, "jamming") for _ in range(2)]
    for i, p in enumerate(poses):
        p["object"], p["trial"] = f"obj{i}", 0
    after = probed(poses, [{"object": "obj2", "trial": 0, "gripper": "jamming", "grippable": True},
                           {"object": "obj3", "trial": 0, "gripper": "jamming", "grippable": False}])
    assert [p["jamming_grippable"] for p in after] == [True, True, True, False, True, True]
    assert poses[2]["jamming_grippable"] is False  # the evaluation's own results are left as they were
    s = ceiling_summary(poses, after)
    assert s["per_category"]["big"]["jamming_grippable_before"] == 50.0
    assert s["per_category"]["big"]["jamming_grippable_after"] == 75.0
    # (big 50 - 25, deformable 100 - 0) / 2 before; (75 - 25, 100) / 2 after
    assert s["ceiling_minus_centroid_before"] == pytest.approx(62.5)
    assert s["ceiling_minus_centroid_after"] == pytest.approx(75.0)
    assert s["jamming_learning_minus_centroid"] == pytest.approx((25.0 + 100.0) / 2)


@pytest.mark.slow  # CI's slow step runs it (the default run stays well under 6 minutes)
def test_probing_a_pose_in_the_cell_finds_the_grasp_the_report_missed(tmp_path: Path) -> None:
    # a report that says the bed cannot grip the small brick: any rectangle on it holds in the real cell
    pose = _pose("small", False, False, True, "parallel", jamming_grippable=False)
    pose.update({"object": "shape-brick-eval", "trial": 0})
    report = tmp_path / "planner.json"
    report.write_text(json.dumps({"pose_results": [pose]}))
    proc = gripcell("probe", "planner", "--report", str(report), "--rects", "2", "--workers", "1",
                    "--out", str(tmp_path), "--json")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["probed"] == {"jamming": 1, "parallel": 0} and s["turned"]["jamming"] == 1
    assert s["per_category"]["small"]["jamming_grippable_after"] == 100.0
    assert "Small and stable | 1 | 0.0 | 100.0" in (tmp_path / "ceiling.md").read_text()


@pytest.mark.slow  # among the default run's longest (33 to 53 s beside an evaluation): CI's slow step runs it
def test_a_file_that_is_not_an_eval_report_is_refused_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "planner.json"
    bad.write_text(json.dumps({"poses": [{"object": "x"}]}))  # a calibration report, say
    _one_line_exit_2(gripcell("probe", "planner", "--report", str(bad)), "not an eval planner report")
    _one_line_exit_2(gripcell("probe", "planner", "--report", str(tmp_path / "none.json")), "not an eval planner")
    shipped = json.loads(Path("reports/planner/planner.json").read_text())
    bad.write_text(json.dumps({"pose_results": shipped["pose_results"][:3], "through": "loop"}))
    _one_line_exit_2(gripcell("probe", "planner", "--report", str(bad)), "its poses ran through the one loop")


def test_a_flat_plate_is_named_by_its_size_in_millimetres() -> None:
    from sim_cell._pybullet import pb
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    with GraspTrialCell(TrialConfig(object="flat-50x30x3")) as cell:
        box = pb.getCollisionShapeData(cell.object, -1, physicsClientId=cell._c)[0][3]  # a box's full extents
        lo, hi = cell.aabb()
    assert list(box) == pytest.approx([0.050, 0.030, 0.003])
    assert 0.003 <= hi[2] - lo[2] <= 0.0052  # it lies flat, at a random yaw (an AABB has up to 1 mm margins)
    _one_line_exit_2(gripcell("plan", "--object", "flat-50x30x0"), "plate sizes must be 1 to 300 mm")
    _one_line_exit_2(gripcell("plan", "--object", "flat-50x30x3-gold"), "unknown material 'gold'")


def test_a_steel_plate_weighs_what_its_density_says() -> None:
    from sim_cell._pybullet import pb
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    for name, density in (("flat-50x30x3", 1200.0), ("flat-50x30x3-steel", 7850.0)):
        with GraspTrialCell(TrialConfig(object=name)) as cell:
            mass = pb.getDynamicsInfo(cell.object, -1, physicsClientId=cell._c)[0]
        assert mass == pytest.approx(density * 0.05 * 0.03 * 0.003)


def test_the_flat_sweep_table_gives_each_plate_its_own_held_rate() -> None:
    from app.planner.flat_probe import plate_name, sweep_table

    poses = []
    for held in (True, False, True):  # the 30 mm plate, 2 mm thick: held in 2 of 3 poses by the bed's learned pick
        p = _pose("flat", held, False, True, "jamming")
        p["object"] = plate_name(30, 2)
        poses.append(p)
    p = _pose("flat", False, True, False, "jamming")
    p["object"] = plate_name(50, 2)
    poses.append(p)
    table = sweep_table(poses, (30.0, 50.0), (2.0, 3.0))
    assert plate_name(30, 2) == "flat-30x18x2" and plate_name(30, 2, "steel") == "flat-30x18x2-steel"
    assert table["jamming_learning"]["2"] == {"30": pytest.approx(200 / 3), "50": 0.0}
    assert table["jamming_centroid"]["2"]["50"] == 100.0
    assert table["parallel_learning"]["3"] == {"30": None, "50": None}  # not tried: no rate, not a zero


@pytest.mark.slow  # CI's slow step runs it
def test_the_flat_sweep_tries_each_plate_in_the_cell_and_writes_its_table_and_plot(tmp_path: Path) -> None:
    proc = gripcell("probe", "flat", "--lengths-mm", "50", "--thicknesses-mm", "8", "--materials", "plastic",
                    "--poses", "1", "--hold-s", "1", "--workers", "1", "--out", str(tmp_path), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    rates = {m: out["table"]["plastic"][m]["8"]["50"] for m in ("jamming_learning", "jamming_centroid",
                                                                 "parallel_learning")}
    assert all(r in (0.0, 100.0) for r in rates.values())  # one pose: held or not
    assert out["pooled"]["plastic"]["all"]["poses"] == 1
    report = json.loads((tmp_path / "flat.json").read_text())
    assert report["pose_results"][0]["object"] == "flat-50x30x8" and report["pose_results"][0]["category"] == "flat"
    assert (tmp_path / "flat.png").stat().st_size > 0 and "| plastic | 8 | 1 |" in (tmp_path / "flat.md").read_text()
    from app.run.inspect_rrd import read_recording

    logged = read_recording(tmp_path / "flat.rrd")
    assert "| plastic | 8 | 1 |" in logged["eval/report"][0][1][0]  # the table, beside each pose's plan
    assert "flat-50x30x8 pose 0 (flat)" in logged["eval/pose"][0][1][0]
    _one_line_exit_2(gripcell("probe", "flat", "--materials", "gold"), "--materials")
    _one_line_exit_2(gripcell("probe", "flat", "--thicknesses-mm", "2,x"), "--thicknesses-mm")
