"""`gripcell bench pick`: its object sets and its summary (the runs themselves are the loop's, tested in e2e)."""

from __future__ import annotations

from app.planner.data import EVAL_URDFS, TRAIN_URDFS
from app.run.pick_bench import OUTSIDE, fresh_objects, summary


def test_fresh_objects_are_in_no_training_or_evaluation_set() -> None:
    fresh = fresh_objects(20)
    assert len(fresh) == 20 == len(set(fresh))
    ids = {int(o.split("/")[1]) for o in fresh}
    assert not ids & set(TRAIN_URDFS) and not ids & set(EVAL_URDFS)
    assert min(ids) == 700 and max(ids) == 999  # spread over the whole range
    assert not set(fresh) & set(OUTSIDE)
    assert fresh_objects(0) == []


def test_the_summary_counts_success_breaks_and_drops_per_set_and_gripper() -> None:
    def run(s: str, g: str, ok: bool, broken: bool = False, regrasps: int = 0) -> dict:
        return {"set": s, "gripper": g, "category": "big", "outcome": "success" if ok else "failure", "broken": broken,
                "dropped": not ok, "peak_force_true_n": 2.0, "force_limit_n": 1.0 if broken else None,
                "object": "o", "pose": 0, "reason": "r", "attempts": 1 + regrasps, "regrasps": ["lost"] * regrasps}
    runs = [run("evaluation", "parallel", True), run("evaluation", "jamming", False, broken=True),
            run("fresh", "parallel", True, regrasps=2), run("fresh", "parallel", False)]
    s = summary(runs)
    assert s["sets"]["evaluation"] == {"runs": 2, "success": 0.5, "first_grasp": 0.5, "regrasps": 0, "breaks": 1,
                                       "drops": 1, "over_limit": 1}
    assert s["sets"]["fresh"]["success"] == 0.5 and s["grippers"]["fresh"]["parallel"]["runs"] == 2
    assert s["sets"]["fresh"]["first_grasp"] == 0.0 and s["sets"]["fresh"]["regrasps"] == 2  # placed at the third
    assert len(s["failures"]) == 2


def test_the_summary_judges_each_bed_press_against_its_target() -> None:
    def bed(peak: float) -> dict:
        return {"set": "evaluation", "gripper": "jamming", "category": "big", "outcome": "success", "broken": False,
                "dropped": False, "peak_force_true_n": 5.0, "force_limit_n": None, "object": "o", "pose": 0,
                "reason": "r", "press_peak_n": peak, "target_force_n": 25.0}
    s = summary([bed(26.2), bed(30.0), bed(22.0)])  # 5 %, 20 %, 12 %
    press = s["press"]["evaluation"]
    assert press["presses"] == 3 and press["within"] == 2 and abs(press["worst_pct"] - 20.0) < 1e-9
    assert s["jaws_peak_true_n"]["evaluation"] is None  # no jaws ran
