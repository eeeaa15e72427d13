"""`gripcell probe flat`: when is a flat object hard for the jamming gripper? A sweep over plates.

The seed finds flat objects hard for the jamming gripper (its Table I: the pliers out of reach, the
pedal and the wiper held 2 of 3). The pin bed holds by squeezing sides and by suction on a sealed
top: a plate thinner than the pins' capsule radius offers no side to squeeze, and a plate smaller
than the head leaves few sealed pins to carry the plate's weight. Here plates `flat-LxWxT[-steel]`
(plastic, 1200 kg/m^3, and steel, 7850: the seed's jamming gripper could not grasp its pliers at
all, a metal tool) over a grid of lengths and thicknesses (width 0.6 L) are planned and tried as in `eval planner`:
the bed at its learned rectangle and at the centroid, the jaws at theirs, each held 15 s, 3 random
yaws per plate. None of these plates is in training or in the evaluation set.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from app.errors import EXIT_OK, BadInput
from app.machine import machine
from app.planner.data import GRIPPER_NAMES
from app.planner.evaluation import METHOD_TITLES, METHODS, aggregate, pose_records, run_evaluation
from app.verbs import int_in, number_in

LENGTHS_MM = (30.0, 50.0, 75.0, 100.0)
THICKNESSES_MM = (2.0, 3.0, 5.0, 8.0, 11.0)  # under the 12 mm of the flat category
WIDTH_RATIO = 0.6


MATERIALS = ("plastic", "steel")  # the seed's bed could not grasp its pliers, a metal flat object


def plate_name(length_mm: float, thickness_mm: float, material: str = "plastic") -> str:
    """The sweep's plate of that length and thickness (its width WIDTH_RATIO of the length)."""
    from sim_cell.objects.shapes import flat_name  # the catalog reads its data file on import: not at CLI start

    return flat_name(length_mm, WIDTH_RATIO * length_mm, thickness_mm, material)


def _mm_list(text: str, flag: str) -> tuple[float, ...]:
    from sim_cell.objects.shapes import FLAT_MAX_MM, FLAT_MIN_MM

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise BadInput(f"{flag}: comma-separated millimetres, got {text!r}") from None
    if not values or not all(FLAT_MIN_MM <= v <= FLAT_MAX_MM for v in values):
        raise BadInput(f"{flag}: sizes must be {FLAT_MIN_MM:g} to {FLAT_MAX_MM:g} mm, got {text!r}")
    return values


def sweep_table(poses: list[dict], lengths: tuple[float, ...], thicknesses: tuple[float, ...],
                material: str = "plastic") -> dict:
    """Per method, the held rate (%) of every plate of a material: {method: {thickness: {length: rate}}}."""
    out: dict = {}
    for m in METHODS:
        out[m] = {}
        for t in thicknesses:
            row = {}
            for length in lengths:
                rows = [p for p in poses if p["object"] == plate_name(length, t, material)]
                row[f"{length:g}"] = 100.0 * float(np.mean([p["methods"][m]["gh"] for p in rows])) if rows else None
            out[m][f"{t:g}"] = row
    return out


def pooled(poses: list[dict], materials: tuple[str, ...], lengths: tuple[float, ...],
           thicknesses: tuple[float, ...]) -> dict:
    """Per material and thickness (and "all"), pooled over the lengths: each method's held rate (%), auto's,
    and how often auto took the jaws."""
    out: dict = {}
    for mat in materials:
        out[mat] = {}
        for t in (*thicknesses, None):
            names = {plate_name(length, tt, mat) for length in lengths for tt in ([t] if t else thicknesses)}
            rows = [p for p in poses if p["object"] in names]
            if not rows:
                continue
            rate = {m: 100.0 * float(np.mean([p["methods"][m]["gh"] for p in rows])) for m in METHODS}
            out[mat]["all" if t is None else f"{t:g}"] = rate | {
                "poses": len(rows), "auto": 100.0 * float(np.mean([p["auto_gh"] for p in rows])),
                "auto_took_jaws": 100.0 * float(np.mean([p["chosen"] == "parallel" for p in rows]))}
    return out


def pooled_markdown(pools: dict) -> str:
    lines = ["## Pooled over the lengths: Grasp-and-Hold %", "",
             "| material | thickness (mm) | poses | " + " | ".join(METHOD_TITLES[m] for m in METHODS) +
             " | auto | auto took the jaws % |", "|---" * (5 + len(METHODS)) + "|"]
    for mat, rows in pools.items():
        for t, e in rows.items():
            cells = " | ".join(f"{e[m]:.1f}" for m in METHODS)
            lines.append(f"| {mat} | {t} | {e['poses']} | {cells} | {e['auto']:.1f} | {e['auto_took_jaws']:.1f} |")
    return "\n".join(lines) + "\n\n"


def sweep_markdown(tables: dict, lengths: tuple[float, ...], command: str, header: str, pools: dict) -> str:
    lines = [f"# {command}", "", header, "", pooled_markdown(pools)]
    for (material, m), table in ((k, t) for k, t in tables.items()):
        lines += [f"## {material.capitalize()} plates, {METHOD_TITLES[m].lower()}: Grasp-and-Hold % (15 s)", "",
                  "| thickness (mm) | " + " | ".join(f"{v:g} x {WIDTH_RATIO * v:g} mm" for v in lengths) + " |",
                  "|---" * (1 + len(lengths)) + "|"]
        for t, row in table.items():
            lines.append(f"| {t} | " + " | ".join("-" if v is None else f"{v:.0f}" for v in row.values()) + " |")
        lines.append("")
    return "\n".join(lines)


def sweep_plot(tables: dict, lengths: tuple[float, ...], thicknesses: tuple[float, ...], path: Path) -> None:
    """One held-rate map per material and method: plate length across, thickness up."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    materials = list(dict.fromkeys(k[0] for k in tables))
    fig, axes = plt.subplots(len(materials), len(METHODS), figsize=(11, 3.4 * len(materials)), sharey=True,
                             squeeze=False, layout="constrained")
    for ax, (material, m) in zip(axes.ravel(), tables):
        table = tables[material, m]
        grid = np.array([[np.nan if v is None else v for v in table[f"{t:g}"].values()] for t in thicknesses])
        im = ax.imshow(grid, origin="lower", vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
        for (i, j), v in np.ndenumerate(grid):
            ax.text(j, i, "-" if np.isnan(v) else f"{v:.0f}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(lengths)), [f"{v:g}" for v in lengths])
        ax.set_yticks(range(len(thicknesses)), [f"{v:g}" for v in thicknesses])
        ax.set_title(f"{material}: {METHOD_TITLES[m]}", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel(f"plate length (mm), width {WIDTH_RATIO:g} x")
    for row in axes:
        row[0].set_ylabel("thickness (mm)")
    fig.colorbar(im, ax=axes, label="Grasp and Hold (%)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def flat_command(args: argparse.Namespace) -> int:
    """`gripcell probe flat`: the flat-plate sweep: a table, a plot, and a recording of every pose's plan."""
    from app.run.recorder import save_planner_report
    from perception.grasp.weights import PlannerWeightsError, load_weights
    from sim_cell.grippers.jamming import JammingDesign
    from sim_cell.objects.shapes import FLAT_MATERIALS

    lengths, thicknesses = _mm_list(args.lengths_mm, "--lengths-mm"), _mm_list(args.thicknesses_mm, "--thicknesses-mm")
    materials = tuple(args.materials.split(","))
    if not set(materials) <= set(FLAT_MATERIALS):
        raise BadInput(f"--materials: each one of {', '.join(FLAT_MATERIALS)}, got {args.materials!r}")
    try:
        load_weights(GRIPPER_NAMES)
    except PlannerWeightsError as err:
        raise BadInput(str(err)) from None
    start = time.perf_counter()
    plates = [plate_name(length, t, mat) for mat in materials for t in thicknesses for length in lengths]
    poses = run_evaluation(plates, args.poses, args.hold_s, args.workers)
    by_material = {mat: sweep_table(poses, lengths, thicknesses, mat) for mat in materials}
    tables = {(mat, m): by_material[mat][m] for mat in materials for m in METHODS}
    wall = time.perf_counter() - start
    command = (f"gripcell probe flat --lengths-mm {args.lengths_mm} --thicknesses-mm {args.thicknesses_mm} "
               f"--materials {args.materials} --poses {args.poses} --hold-s {args.hold_s:g}")
    bed = JammingDesign()
    densities = ", ".join(f"{k} {FLAT_MATERIALS[k]:g}" for k in materials)
    header = (f"{machine()}, {wall:.0f} s; {len(poses)} poses; densities (kg/m^3) {densities}; width "
              f"{WIDTH_RATIO:g} x length; the bed is {bed.head_width_m * 1000:.1f} mm wide, its pins' capsule radius "
              f"{bed.pin_radius_m * 1000:.1f} mm")
    args.out.mkdir(parents=True, exist_ok=True)
    pools = pooled(poses, materials, lengths, thicknesses)
    text = sweep_markdown(tables, lengths, command, header, pools)
    (args.out / "flat.md").write_text(text)
    (args.out / "flat.json").write_text(json.dumps(
        {"command": command, "machine": machine(), "wall_s": wall, "table": by_material, "pooled": pools,
         "pose_results": pose_records(poses)}, indent=1))
    sweep_plot(tables, lengths, thicknesses, args.out / "flat.png")
    save_planner_report(args.out / "flat.rrd", text, aggregate(poses), poses)
    print(json.dumps({"table": by_material, "pooled": pools, "wall_s": wall}) if args.json else text)
    return EXIT_OK


def add_flat_options(pr: argparse.ArgumentParser) -> None:
    """The `flat` target's options on `gripcell probe`."""
    pr.add_argument("--lengths-mm", default=",".join(f"{v:g}" for v in LENGTHS_MM), help="flat: plate lengths (mm)")
    pr.add_argument("--thicknesses-mm", default=",".join(f"{v:g}" for v in THICKNESSES_MM),
                    help="flat: plate thicknesses (mm)")
    pr.add_argument("--materials", default=",".join(MATERIALS), help="flat: plastic, aluminium, steel")
    pr.add_argument("--poses", type=int_in(1, 100), default=3, help="flat: random yaws per plate")
    pr.add_argument("--hold-s", type=number_in(0, 600.0, True), default=15.0, help="flat: Grasp-and-Hold time (s)")
