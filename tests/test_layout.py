"""The package layout STYLE.md fixes: runtime never imports training, and only sim_cell imports pybullet.

A learned model's folder holds the model, the preprocessing training and runtime share, weights I/O,
the data set and training; runtime imports the first three. The static checks read every import
(function-local ones too) with `ast`; the dynamic one imports the runtime in a fresh interpreter and
looks at what it loaded.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import HANG_GUARD_S

ROOT = Path(__file__).resolve().parents[1]
TRAINING = ("perception.force.train", "perception.grasp.training", "perception.force.lstm.train")  # the modules that
# fit the networks
RUNTIME_PACKAGES = ("sim_cell", "controllers", "perception")  # scanned for training imports (app: the dynamic test)
PYBULLET_FREE = ("app", "controllers", "perception")  # sim_cell is the only package that imports pybullet


def module_name(path: Path, root: Path) -> str:
    """The dotted name of a source file under root (a package's __init__ is the package)."""
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in a file, at any depth; relative imports resolved.

    `from a.b import c` yields both a.b and a.b.c, since c may be a submodule."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            found += [(node.lineno, module)] + [(node.lineno, f"{module}.{alias.name}") for alias in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module":
            found += [(node.lineno, a.value) for a in node.args[:1] if isinstance(a, ast.Constant)]
    return found


def sources(packages: tuple[str, ...]) -> list[Path]:
    return sorted(p for pkg in packages for p in (ROOT / pkg).rglob("*.py"))


def offenders(paths: list[Path], banned: tuple[str, ...], root: Path = ROOT) -> list[str]:
    """'file:line imports module' for each import of a banned module or one of its submodules."""
    return [f"{p.relative_to(root)}:{line} imports {mod}" for p in paths for line, mod in imports_of(p, root)
            if any(mod == b or mod.startswith(b + ".") for b in banned)]


def test_the_import_reader_sees_function_local_relative_and_from_package_imports(tmp_path: Path) -> None:
    src = tmp_path / "perception" / "force" / "thing.py"
    src.parent.mkdir(parents=True)
    src.write_text("def f():\n    from .train import TrainConfig\n\n\ndef g():\n    from perception.grasp import training\n"
                   "\n\nimport importlib\nimportlib.import_module('perception.force.train')\n")
    assert offenders([src], TRAINING, tmp_path) == ["perception/force/thing.py:2 imports perception.force.train",
                                          "perception/force/thing.py:2 imports perception.force.train.TrainConfig",
                                          "perception/force/thing.py:6 imports perception.grasp.training",
                                          "perception/force/thing.py:10 imports perception.force.train"]


def test_no_runtime_module_imports_training() -> None:
    training_files = {ROOT / (m.replace(".", "/") + ".py") for m in TRAINING}
    assert all(p.exists() for p in training_files), "a training module moved: update TRAINING"
    runtime = [p for p in sources(RUNTIME_PACKAGES) if p not in training_files]
    assert {ROOT / "perception/force/origripnet.py", ROOT / "perception/grasp/weights.py"} <= set(runtime)
    assert offenders(runtime, TRAINING) == []


def test_importing_and_loading_the_runtime_loads_no_training_module() -> None:
    script = (
        "import json, sys\n"
        "import app.run.loop, app.cli, perception.force.origripnet, perception.grasp.planner, perception.grasp.weights\n"
        "from perception.force import check_force_source\n"
        "check_force_source('origripnet', 'origami3')  # loads the shipped networks\n"
        "perception.grasp.weights.load_weights(('jamming', 'parallel'))\n"
        f"print(json.dumps(sorted(m for m in sys.modules if m in {TRAINING!r})))\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1]) == []


def test_only_sim_cell_imports_pybullet() -> None:
    # sim_cell._pybullet hands out the pybullet module itself, so importing it is importing pybullet
    banned = ("pybullet", "pybullet_data", "pybullet_utils", "pybullet_envs", "sim_cell._pybullet")
    assert offenders(sources(PYBULLET_FREE), banned) == []


# ----- app/: one subpackage per subsystem, each registering its own verbs ------------------------------
MAX_APP_MODULE_LINES = 400  # the cap: a module past it is split by what it holds
VERB_OWNERS = {"run": {"run", "inspect", "view", "bench"}, "force": {"collect", "train", "eval", "export"},
               "planner": {"plan", "calibrate", "probe"}, "campaign": {"campaign"}}  # subsystem -> its verbs
SUBSYSTEMS = {"run", "force", "planner", "fragile", "campaign", "lstm"}  # fragile adds no verb: it is `bench fragile`'s
# target; lstm neither: it is a target of collect, train and eval


def test_no_app_module_is_over_400_lines() -> None:
    long = {str(p.relative_to(ROOT)): n for p in sources(("app",)) if (n := len(p.read_text().splitlines())) > MAX_APP_MODULE_LINES}
    assert long == {}, f"split these by what they hold (at most {MAX_APP_MODULE_LINES} lines): {long}"


def _subsystem(module: str) -> str:
    """app.<subsystem>.<module> -> subsystem."""
    parts = module.split(".")
    assert parts[0] == "app" and len(parts) >= 3, f"{module} is no subsystem's module"
    return parts[1]


def _registered(register) -> tuple[dict, dict]:  # noqa: ANN001 - a subsystem's commands.register
    """The parsers a registrar adds to a fresh top level, and the handlers it returns."""
    import argparse

    sub = argparse.ArgumentParser().add_subparsers(dest="command")
    handlers = register(sub)
    return dict(sub.choices), handlers


def test_each_subsystem_registers_its_own_verbs_and_cli_only_collects_them() -> None:
    from app import cli

    assert {p.parent.name for p in (ROOT / "app").glob("*/__init__.py")} == SUBSYSTEMS
    union: dict[str, object] = {}
    for register in cli.registrars():
        owner = _subsystem(register.__module__)
        parsers, handlers = _registered(register)
        assert register.__module__ == f"app.{owner}.commands"
        assert set(parsers) == set(handlers) == VERB_OWNERS[owner], f"app.{owner} registers {sorted(parsers)}"
        assert not set(handlers) & set(union), f"verbs registered twice: {set(handlers) & set(union)}"
        union |= handlers
    parser, handlers = cli.build()
    top = next(a for a in parser._actions if a.dest == "command")
    assert set(top.choices) == set(handlers) == set(union) == set().union(*VERB_OWNERS.values())


def test_each_target_is_handled_by_the_subsystem_it_names() -> None:
    from app import cli
    from app.verbs import ByTarget

    for register in cli.registrars():
        owner = _subsystem(register.__module__)
        parsers, handlers = _registered(register)
        for verb, handler in handlers.items():
            if not isinstance(handler, ByTarget):
                assert _subsystem(handler.__module__) == owner, f"{verb} is handled in {handler.__module__}"
                continue
            what = next(a for a in parsers[verb]._actions if a.dest == "what")
            assert set(handler.targets) == set(what.choices), f"{verb}: targets {sorted(handler.targets)}"
            for target, fn in handler.targets.items():  # `bench fragile` in app.fragile, `bench loop` in app.run
                want = target if target in SUBSYSTEMS else owner
                assert _subsystem(fn.__module__) == want, f"{verb} {target} is handled in {fn.__module__}"


def test_cli_defines_no_parser_beyond_the_top_level() -> None:
    calls = [n.func.attr for n in ast.walk(ast.parse((ROOT / "app/cli.py").read_text()))
             if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)]
    assert calls.count("add_subparsers") == 1
    assert not {"add_parser", "add_argument", "add_argument_group", "add_mutually_exclusive_group"} & set(calls)


TRUTH_FIELDS = {"load_cell_force_n", "object_pose", "markers_m", "finger_q"}  # Observation's truth
OBJECT_TRUTH = {"start_pose", "half_extents_m", "break_force_n", "grip_yaw_rad"}  # the cell's ObjectSpec


def _truth_reads(path: Path) -> list[str]:
    """Lines of a module that read the simulator's truth without a `# truth:` comment saying why."""
    text = path.read_text()
    lines = text.splitlines()
    found = []
    for node in ast.walk(ast.parse(text)):
        if not isinstance(node, ast.Attribute):
            continue
        base = node.value
        on_observation = node.attr in TRUTH_FIELDS and isinstance(base, ast.Name) and base.id in ("obs", "observation")
        on_object = node.attr in OBJECT_TRUTH or (node.attr == "object" and isinstance(base, ast.Name) and base.id == "cell")
        if (on_observation or on_object) and "# truth:" not in lines[node.lineno - 1]:
            found.append(f"{path.name}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    return found


def test_no_controller_planner_or_estimator_reads_the_simulators_truth() -> None:
    """The object's pose, extents and break force, the true force, joint angles and markers only judge."""
    reads = [r for folder in ("controllers", "perception") for path in sorted((ROOT / folder).rglob("*.py"))
             for r in _truth_reads(path)]
    assert reads == [], "\n".join(reads)


def test_the_truth_check_finds_a_read(tmp_path: Path) -> None:
    bad = tmp_path / "probe.py"
    bad.write_text("def f(obs, cell):\n    return obs.object_pose, cell.object.start_pose\n"
                   "def g(obs):\n    return obs.load_cell_force_n  # truth: an oracle may, and says why\n")
    assert len(_truth_reads(bad)) == 3  # the pose, the cell's object and its start pose; not the oracle's line
