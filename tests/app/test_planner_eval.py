"""Table I's arithmetic: rates per category, and the seed's category-averaged margins."""

from __future__ import annotations

import pytest

from app.planner.evaluation import METHODS, aggregate, category_margins, paired, summary


def _pose(category: str, jl: bool, jc: bool, pl: bool, chosen: str, jamming_grippable: bool = True) -> dict:
    methods = {m: {"pred": True, "gh": held} for m, held in zip(METHODS, (jl, jc, pl))}
    auto = methods["jamming_learning" if chosen == "jamming" else "parallel_learning"]["gh"]
    return {"object": f"{category}-{len(str(methods))}", "category": category, "methods": methods,
            "parallel_grippable": True, "jamming_grippable": jamming_grippable, "auto_gh": auto, "chosen": chosen,
            "plan_s": 0.1}


def test_margins_weigh_every_category_the_same_as_the_seed_does():
    # 8 big poses where learning and the centroid tie, 2 deformable ones where only learning holds
    poses = [_pose("big", True, True, False, "jamming") for _ in range(8)]
    poses += [_pose("deformable", True, False, True, "parallel") for _ in range(2)]
    table = aggregate(poses)
    assert table["all"]["jamming_learning"]["gh"] == 100.0 and table["all"]["jamming_centroid"]["gh"] == 80.0
    margins = category_margins(table)
    assert margins["categories"] == ["big", "deformable"]  # categories without poses are left out
    assert margins["jamming_learning_minus_centroid"] == pytest.approx((0.0 + 100.0) / 2)  # not the pooled 20
    assert margins["auto_minus_always_parallel"] == pytest.approx((100.0 + 0.0) / 2)
    assert margins["per_category"]["deformable"]["poses"] == 2


def test_poses_the_bed_cannot_grip_are_left_out_like_the_seeds_dashes():
    # big: 2 poses where learning holds and the centroid not, 2 the bed cannot grip at all;
    # unstable: the bed grips none of its 3 poses, so that category drops out of the grippable average
    poses = [_pose("big", True, False, True, "jamming") for _ in range(2)]
    poses += [_pose("big", False, False, True, "parallel", jamming_grippable=False) for _ in range(2)]
    poses += [_pose("unstable", False, False, True, "parallel", jamming_grippable=False) for _ in range(3)]
    table = aggregate(poses)
    assert table["big"]["jamming_learning"]["gh"] == 50.0
    assert table["big"]["jamming_learning"]["gh_grippable"] == 100.0
    assert table["big"]["jamming_centroid"]["gh_grippable"] == 0.0
    assert table["big"]["jamming_grippable_poses"] == 2 and table["unstable"]["jamming_grippable_poses"] == 0
    margins = category_margins(table)
    assert margins["jamming_learning_minus_centroid"] == pytest.approx((50.0 + 0.0) / 2)
    assert margins["grippable_categories"] == ["big"]
    assert margins["jamming_learning_minus_centroid_grippable"] == pytest.approx(100.0)
    # a planner holding every grippable pose: big 50 % against the centroid's 0, unstable 0 against 0
    assert margins["jamming_ceiling_minus_centroid"] == pytest.approx((50.0 + 0.0) / 2)


def test_paired_counts_only_the_poses_where_the_two_differ():
    # auto takes the bed in 3 poses where only the bed holds, and the jaws in 1 where only the bed holds
    poses = [_pose("big", True, False, False, "jamming") for _ in range(3)]
    poses += [_pose("big", True, False, False, "parallel")]
    poses += [_pose("big", True, True, True, "parallel") for _ in range(20)]  # agree: not evidence either way
    p = paired(poses, "auto", "parallel_learning")
    assert (p["won"], p["lost"]) == (3, 0)
    assert p["sign_test_p"] == pytest.approx(0.25)  # 3 of 3 heads, two-sided: 2 / 2**3
    q = paired(poses, "auto", "jamming_learning")
    assert (q["won"], q["lost"]) == (0, 1) and q["sign_test_p"] == pytest.approx(1.0)
    assert paired(poses[4:], "auto", "parallel_learning") == {"won": 0, "lost": 0, "sign_test_p": 1.0}


def test_the_choices_ceiling_counts_poses_where_either_learned_pick_held():
    poses = [_pose("big", True, False, False, "parallel"), _pose("big", False, False, True, "jamming"),
             _pose("big", False, True, False, "jamming"), _pose("big", True, True, True, "jamming")]
    for p in poses:
        p["plan_s"] = 0.2
    s = summary(poses)
    assert s["either_gh"] == 75.0  # the centroid's hold in the third pose is not a pick the choice could make
    assert s["auto_gh"] == 25.0 and s["paired"]["auto_vs_always_parallel"] == {"won": 0, "lost": 1, "sign_test_p": 1.0}


def test_the_force_loops_count_the_bed_presses_off_target_and_the_jaws_over_their_limit() -> None:
    poses = [_pose("big", True, True, True, "jamming") for _ in range(3)]
    presses = ((25.0, 24.0), (28.0, 26.0), (30.0, 20.0))  # (learning, centroid) press peaks against 25 N
    for pose, (learned, centroid), jaws in zip(poses, presses, (10.0, 12.0, 26.0)):
        pose["methods"]["jamming_learning"].update(press_peak_n=learned, target_force_n=25.0)
        pose["methods"]["jamming_centroid"].update(press_peak_n=centroid, target_force_n=25.0)
        pose["methods"]["parallel_learning"].update(peak_force_true_n=jaws, force_limit_n=25.0)
    c = summary(poses)["closed_loop"]
    assert (c["bed"]["presses"], c["bed"]["within"]) == (6, 4)  # 30 N is 20 % over, 20 N 20 % under
    assert c["bed"]["worst_pct"] == pytest.approx(20.0)
    assert (c["jaws_runs"], c["jaws_over_limit"], c["jaws_peak_true_n"]) == (3, 1, 26.0)


def test_against_an_earlier_report_counts_pose_by_pose_and_the_same_rectangles() -> None:
    from pathlib import Path

    from app.planner.report import against

    now = [_pose("big", True, False, True, "jamming") for _ in range(2)]
    then = [_pose("big", False, False, True, "jamming") for _ in range(2)]
    for i, (a, b) in enumerate(zip(now, then)):
        a["object"] = b["object"] = f"random_urdfs/50{i}/50{i}.urdf"
        a["trial"] = b["trial"] = 0
        for m in METHODS:
            a["methods"][m]["rect"] = [60.0, 60.0, 0.0, 14.0, 14.0]
            b["methods"][m]["rect"] = [60.0 + 5 * i, 60.0, 0.0, 14.0, 14.0]  # the second pose planned elsewhere
    a = against(now, then, Path("old.json"))
    assert a["poses"] == 2
    assert a["this_run"]["jamming_learning_gh"] == 100.0 and a["earlier"]["jamming_learning_gh"] == 0.0
    assert a["by_pose"]["jamming_learning_gh"] == {"won": 2, "lost": 0, "same_rect": 1}
    assert a["by_pose"]["parallel_learning_gh"] == {"won": 0, "lost": 0, "same_rect": 1}
    assert a["by_pose"]["auto_gh"]["same_rect"] is None
