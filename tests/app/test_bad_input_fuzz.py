"""A corpus of bad input, generated from the default scenario: every case exits 2 with one line and leaves no file.

Every leaf field of the scenario gets a wrong type, NaN, +-inf and a huge value (no field may take them); the
zero and negative values the issue found harmful are named one by one; files that are not scenarios, URDFs
PyBullet cannot load and bad flags of every command follow. Each case runs `gripcell` in this process (the
validation refuses before a cell exists, so the corpus takes seconds), in an empty folder that must stay so.
"""

from __future__ import annotations

import dataclasses
import signal
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from app import cli
from app.run.scenario import DEFAULT_SCENARIO, Scenario, load_scenario

BASE = yaml.safe_load(DEFAULT_SCENARIO.read_text())


def _leaves(cls: type, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted field, its type) for every leaf of the scenario, nested configs and optional ones included."""
    for f in dataclasses.fields(cls):
        hint = typing.get_type_hints(cls)[f.name]
        inner = [a for a in typing.get_args(hint) if a is not type(None)] if typing.get_args(hint) else []
        sub = hint if dataclasses.is_dataclass(hint) else next((a for a in inner if dataclasses.is_dataclass(a)), None)
        if sub is not None:
            yield from _leaves(sub, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name, hint


LEAVES = list(_leaves(Scenario))
OPTIONAL_PARENTS = {"cell.fault": {"name": "pressure-bias"}, "cell.pull": {"force_n": 5.0}}


def _with(dotted: str, value: Any) -> dict:
    """The default scenario with one field set (an optional parent gets its required fields)."""
    data = yaml.safe_load(DEFAULT_SCENARIO.read_text())
    node, names = data, dotted.split(".")
    for i, name in enumerate(names[:-1]):
        parent = ".".join(names[: i + 1])
        node = node.setdefault(name, dict(OPTIONAL_PARENTS.get(parent, {})))
    node[names[-1]] = value
    return data


def _bad_values(hint: Any) -> list[Any]:
    base = typing.get_origin(hint) or hint
    wrong_type = {str: [3.5, ["a"], {"a": 1}], bool: ["yes please", 2, 0.5], int: ["many", 2.5, True],
                  float: ["fast", True, [1.0]], tuple: ["(1, 2)", 7.0, [[1.0]]]}
    if base in (typing.Union, typing.types.UnionType):
        base = typing.get_origin(typing.get_args(hint)[0]) or typing.get_args(hint)[0]
    values = list(wrong_type.get(base, ["text"]))
    if base in (float, int):
        values += [float("nan"), float("inf"), float("-inf"), 1e300, -1e300] if base is float else [10**30, -(10**30)]
    if base is tuple:
        values += [[float("nan")] * 4, [1e300] * 4, []]
    return values


def _means_none(dotted: str) -> bool:
    """A field whose range admits +inf as "none given" (the force limit)."""
    cls, names = Scenario, dotted.split(".")
    for name in names[:-1]:
        hint = typing.get_type_hints(cls)[name]
        cls = hint if dataclasses.is_dataclass(hint) else next(a for a in typing.get_args(hint) if a is not type(None))
    meta = getattr(typing.get_type_hints(cls, include_extras=True)[names[-1]], "__metadata__", ())
    return any(getattr(m, "inf_means_none", False) for m in meta)


FIELD_CASES = [(dotted, value) for dotted, hint in LEAVES for value in _bad_values(hint)
               if not (value == float("inf") and _means_none(dotted))]
# The zero and negative values found harmful on the landed code, each refused now
NAMED_CASES = [("cell.physics_hz", 0), ("cell.control_hz", 0), ("cell.wrist.rate_hz", 0), ("cell.overhead.rate_hz", -5),
               ("cell.regulator.time_constant_s", 0), ("cell.regulator.sensor_noise_pa", -1.0), ("cell.seed", -1),
               ("cell.break_force_n", -1), ("cell.break_force_n", 0), ("cell.wrist.width", -5), ("cell.overhead.height", 0),
               ("cell.object_mass_kg", -1.0), ("cell.object_mass_kg", 0), ("cell.object_scale", 0),
               ("grasp.motion.jerk_rad_s3", 0), ("grasp.motion.jerk_rad_s3", -3), ("grasp.carry_motion.velocity_rad_s", 0),
               ("grasp.motion.jerk_rad_s3", 40.0), ("grasp.force_limit_n", 0), ("grasp.target_force_n", -1),
               ("grasp.timeouts.grip", 0), ("max_sim_time_s", 0), ("place_tolerance_m", -0.01),
               ("perception.observer.max_rejects", -1), ("perception.slip.patch", [0.5, 1.5, 0.2, 0.8]),
               ("name", "../outside"), ("name", "a/b"), ("name", ""), ("name", "x" * 300), ("name", ".hidden"),
               ("cell.gripper", "suction"), ("cell.object", "unicorn"), ("cell.object", "x" * 5000),
               ("cell.background", "purple"), ("force_source", "psychic"), ("cell.fault", {"name": "gremlins"}),
               ("cell.fault", {"name": "pressure-bias", "duration_s": 0}), ("cell.object_scale", 2.0),
               ("grasp.no_such_field", 1), ("cell", 5), ("grasp.timeouts", [1, 2])]


@pytest.fixture
def cli_run(tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch):  # noqa: ANN201
    """gripcell's main() in an empty working folder: (exit code, stderr); the folder must stay empty."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def run(*argv: str) -> tuple[int, str]:
        try:
            code = cli.main(list(argv))
        except SystemExit as end:  # argparse's own refusals end so, as they do from the shell
            code = end.code
        return code, capsys.readouterr().err

    yield run
    for s, handler in saved.items():
        signal.signal(s, handler)


def _refused(result: tuple[int, str], work: Path, needle: str = "") -> None:
    code, err = result
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("gripcell: ") and "Traceback" not in err, err
    assert len(lines[0]) < 2500, lines[0][:200]  # a short line, however large the value was
    assert needle in lines[0], lines[0]
    left = [p.name for p in work.iterdir() if p.name != "case.yaml"]
    assert not left, f"left behind: {left}"


def _scenario_file(work: Path, data: Any) -> Path:
    path = work / "case.yaml"
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str | bytes) else data) if not isinstance(data, bytes) \
        else path.write_bytes(data)
    return path


@pytest.mark.slow  # every field of a scenario, one run each (25 s here)
def test_every_field_refuses_wrong_types_nan_inf_and_huge_values(cli_run, tmp_path: Path) -> None:  # noqa: ANN001
    work = tmp_path / "work"
    assert len(FIELD_CASES) > 400  # every leaf of the scenario, five or more values each
    for dotted, value in FIELD_CASES:
        path = _scenario_file(work, _with(dotted, value))
        _refused(cli_run("run", str(path), "--record", str(work / "out.rrd")), work, dotted.rsplit(".", 1)[-1])


@pytest.mark.parametrize(("dotted", "value"), NAMED_CASES, ids=[f"{d}={str(v)[:12]}" for d, v in NAMED_CASES])
def test_named_harmful_values_are_refused(cli_run, tmp_path: Path, dotted: str, value: Any) -> None:  # noqa: ANN001
    work = tmp_path / "work"
    path = _scenario_file(work, _with(dotted, value))
    _refused(cli_run("run", str(path), "--record", str(work / "out.rrd")), work)


NOT_SCENARIOS = {
    "binary": bytes(range(256)) * 4,
    "latin-1": "name: caf\xe9\n".encode("latin-1"),
    "empty": "",
    "a list": "- 1\n- 2\n",
    "deep YAML": "cell:\n  object: " + "[" * 5000 + "]" * 5000 + "\n",
    "deep mapping": "".join(f"{' ' * i}k{i}:\n" for i in range(40)) + " " * 40 + "v: 1\n",
    "alias bomb": "a: &a [x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\n"
                  "name: [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n",
    "duplicate key": "name: one\nname: two\n",
    "huge": "# " + "x" * 400_000 + "\nname: big\n",
    "broken YAML": "cell: [unclosed\n",
    "a python tag": "name: !!python/object/apply:os.system ['true']\n",
    "a NUL byte": "name: a\0b\n",
}


@pytest.mark.parametrize("kind", NOT_SCENARIOS)
def test_files_that_are_not_scenarios_are_refused(cli_run, tmp_path: Path, kind: str) -> None:  # noqa: ANN001
    work = tmp_path / "work"
    path = _scenario_file(work, NOT_SCENARIOS[kind])
    _refused(cli_run("run", str(path), "--record", str(work / "out.rrd")), work)


def test_deep_toml_is_refused(cli_run, tmp_path: Path) -> None:  # noqa: ANN001
    work = tmp_path / "work"
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    _refused(cli_run("run", str(path), "--record", str(work / "out.rrd")), work)


URDFS = {
    "broken XML": "<robot name='x'><link name='a'>",
    "empty": "",
    "not a robot": "<sdf><model/></sdf>",
    "no link": "<robot name='x'/>",
    "a joint to no link": "<robot name='x'><link name='a'/><joint name='j' type='fixed'><parent link='a'/>"
                          "<child link='nowhere'/></joint></robot>",
    "missing mesh": "<robot name='x'><link name='a'><visual><geometry><mesh filename='nowhere.obj'/></geometry>"
                    "</visual></link></robot>",
}


@pytest.mark.parametrize("kind", URDFS)
def test_urdfs_pybullet_cannot_load_are_refused(cli_run, tmp_path: Path, kind: str) -> None:  # noqa: ANN001
    work = tmp_path / "work"
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(URDFS[kind])
    _refused(cli_run("run", "--object", str(urdf), "--record", str(work / "out.rrd")), work, "bad.urdf")


FLAGS = [
    ("run", "--seed", "-1"), ("run", "--seed", "many"), ("run", "--mass", "nan"), ("run", "--mass", "-1"),
    ("run", "--force-limit", "-inf"), ("run", "--break-force", "0"), ("run", "--gripper", "foo"), ("run", "--object", ""),
    ("run", "--fault", "gremlins"), ("run", "--background", "purple"), ("run", "--force-source", "psychic"),
    ("run", "--record", "/dev/full"), ("run", "--record", "out.txt"), ("run", "--record", "/proc/nope/x.rrd"),
    ("run", "no-such-scenario.yaml"), ("run", "--no-such-flag"),
    ("bench", "loop", "--seed", "-2"), ("bench", "pick", "--poses", "0"), ("bench", "pick", "--workers", "0"),
    ("bench", "pick", "--fresh", "999"), ("bench", "slip", "--runs", "0"), ("bench", "slip", "--pull", "-5"),
    ("bench", "fragile", "--objects", "unicorn"), ("bench", "fragile", "--seeds", "0"), ("bench", "teleport"),
    ("inspect", "missing.rrd"), ("view", "missing.rrd"), ("view", "x.rrd", "--port", "0"),
    ("collect", "force", "--out", "data", "--episodes", "0"), ("collect", "force", "--out", "data", "--world", "mars"),
    ("collect", "planner", "--out", "data", "--world", "real"), ("collect", "lstm", "--out", "data", "--suite", "fragile"),
    ("train", "force", "--data", "missing"),
    ("eval", "planner", "--objects", "-1"), ("calibrate", "planner", "--poses", "0"), ("plan", "--object", "unicorn"),
    ("plan", "--top", "0"), ("plan", "--object", "cup", "--out", "picture.bmpx"),
    ("plan", "--object", "cup", "--record", "/dev/full"),
]


@pytest.mark.parametrize("argv", FLAGS, ids=[" ".join(a) for a in FLAGS])
def test_bad_flags_of_every_command_are_refused(cli_run, tmp_path: Path, argv: tuple[str, ...]) -> None:  # noqa: ANN001
    _refused(cli_run(*argv), tmp_path / "work")


def test_the_default_scenario_itself_loads() -> None:  # the corpus is the default scenario with one field off
    assert load_scenario(DEFAULT_SCENARIO).cell.object == BASE["cell"]["object"]
