"""Seed 002's evaluation on the poke data: repeated random sub-sampling (sec. 4.1) and its Tables 3 to 6 and 8.

Per material, five trials: four of its 14 normal sets drawn for testing, two of the rest for validation (which only
picks the kept epoch), the other eight for training. A table's row k is the k-th test set of a trial, its MSE and
PSNR averaged over the five trials. The variations (Table 8): on the tube, each trial draws 4/2/8 of the normal, the
light and the pose sets alike; one network learns the three training parts together and is tested on each
variation's test sets. Beside every LSTM the same-size single-frame network (`single-frame` preset) learns the same
windows' last frames: on loading and unloading at the same deformation its error shows what the sequence adds.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from app.campaign.engine import Done, Engine, LocalEngine
from perception.force.dataset import write_bytes_atomic
from perception.force.lstm.config import PRESETS
from perception.force.lstm.dataset import PokeDataset
from perception.force.lstm.metrics import mean_psnr_db, mse_n2
from perception.force.lstm.preprocess import prepare_sequence
from perception.force.lstm.train import TrainConfig, train, windows
from sim_cell.deformable import MATERIALS

Log = Callable[[str], None]
VARIED = "tube"
VARIATIONS = ("normal", "light", "pose")


@dataclass(frozen=True)
class EvalConfig:
    """The protocol's split and the training of each of its networks."""

    trials: int = 5  # the seed's five
    test_sets: int = 4  # per trial (the seed's)
    val_sets: int = 2  # per trial (the seed's)
    train: TrainConfig = field(default_factory=TrainConfig)  # each network's training (the seed's optimiser)
    seed: int = 0  # the trials' draws


@dataclass(frozen=True)
class Recording:
    """One poke set, prepared for the networks; the truth only labels and judges."""

    id: str
    features: np.ndarray  # (N, 400) prepared frames
    force_n: np.ndarray  # (N,) the load cell (truth)
    stage_m: np.ndarray  # (N,) the stage's travel (the deformation's measure for the hysteresis)
    loading: np.ndarray  # (N,) bool
    stamp_s: np.ndarray  # (N,)


@dataclass(frozen=True)
class TestResult:
    """One network on one test set: its estimates from the first full window on."""

    set_id: str
    truth_n: np.ndarray  # (M,) the load cell at each estimated frame
    lstm_n: np.ndarray  # (M,)
    single_n: np.ndarray  # (M,) the single-frame network at the same frames
    stage_m: np.ndarray
    loading: np.ndarray
    stamp_s: np.ndarray


def load(dataset: PokeDataset, material: str, variation: str = "normal") -> list[Recording]:
    """A material's sets of one variation, by set index, prepared with the seed's preprocessing."""
    pre = PRESETS["seed"].preprocess
    out = []
    for ep in sorted(dataset.select(material=material, variation=variation), key=lambda e: e.meta["index"]):
        a = dataset.load(ep)
        out.append(Recording(ep.id, prepare_sequence(a["rgb"], pre), a["force_n"].astype(np.float64),
                             a["stage_m"].astype(np.float64), a["loading"], a["stamp_s"].astype(np.float64)))
    return out


def draw(n: int, cfg: EvalConfig, rng: np.random.Generator) -> tuple[list[int], list[int], list[int]]:
    """One trial's test, validation and training set indices out of n."""
    order = [int(i) for i in rng.permutation(n)]
    t, v = cfg.test_sets, cfg.val_sets
    return order[:t], order[t:t + v], order[t + v:]


def fit_both(train_recs: list[Recording], val_recs: list[Recording], cfg: EvalConfig, seed: int,
             log: Log) -> tuple:  # (lstm net, its history, single-frame net, its history)
    """The LSTM and the same-size single-frame network trained on the same recordings."""
    pairs_t = [(r.features, r.force_n) for r in train_recs]
    pairs_v = [(r.features, r.force_n) for r in val_recs]
    lstm, hl = train(pairs_t, pairs_v, replace(cfg.train, seed=seed), log)
    single_cfg = replace(cfg.train, model=PRESETS["single-frame"], seed=seed)
    single, hs = train(pairs_t, pairs_v, single_cfg, log)
    return lstm, hl, single, hs


def test_on(lstm, single, rec: Recording) -> TestResult:  # noqa: ANN001 - LSTMForceNet (torch, training side)
    """Both networks' estimates on one test set, at every frame from the LSTM's first full window."""
    steps = lstm.cfg.steps
    wins, truth = windows(rec.features, rec.force_n, steps)
    ones, _ = windows(rec.features[steps - 1:], rec.force_n[steps - 1:], 1)
    s = slice(steps - 1, None)
    return TestResult(rec.id, truth, lstm.force_n(wins), single.force_n(ones), rec.stage_m[s], rec.loading[s],
                      rec.stamp_s[s])


@dataclass(frozen=True)
class TrialJob:
    """One trial of one group (a material's normal sets, or the tube's three variations): a worker's job."""

    group: str  # a material, or "variations"
    trial: int  # 0-based
    data: str  # the poke data set's directory
    out: str  # where the trial's file goes
    cfg: EvalConfig

    @property
    def path(self) -> Path:
        return Path(self.out) / "trials" / f"{self.group}_{self.trial}.npz"


def run_trial(job: TrialJob) -> str:
    """Draw the trial's split, train both networks, test them, and save the trial (atomically); its file."""
    cfg, dataset = job.cfg, PokeDataset(Path(job.data))
    groups = list(MATERIALS) + ["variations"]
    rng = np.random.default_rng([cfg.seed, job.trial, groups.index(job.group)])
    by_var = ({v: load(dataset, VARIED, v) for v in VARIATIONS} if job.group == "variations"
              else {"normal": load(dataset, job.group)})
    draws = {v: draw(len(recs), cfg, rng) for v, recs in by_var.items()}
    train_recs = [by_var[v][i] for v, d in draws.items() for i in d[2]]
    val_recs = [by_var[v][i] for v, d in draws.items() for i in d[1]]
    quiet: Log = lambda s: None  # noqa: E731 - a worker's epochs would interleave; the parent tells the trials
    lstm, hl, single, hs = fit_both(train_recs, val_recs, cfg, cfg.seed + 100 * groups.index(job.group) + job.trial,
                                    quiet)
    tests = [(v, test_on(lstm, single, by_var[v][i])) for v, d in draws.items() for i in d[0]]
    arrays: dict[str, np.ndarray] = {}
    for j, (_, t) in enumerate(tests):
        for key in ("truth_n", "lstm_n", "single_n", "stage_m", "loading", "stamp_s"):
            arrays[f"{j}_{key}"] = getattr(t, key)
    for name, h in (("lstm", hl), ("single", hs)):
        arrays[f"{name}_train_mse"], arrays[f"{name}_val_mse"] = np.array(h.train_mse), np.array(h.val_mse)
    meta = {"tests": [[v, t.set_id] for v, t in tests], "best_epoch": {"lstm": hl.best_epoch, "single": hs.best_epoch},
            "train_s": hl.train_s + hs.train_s, "train_sets": [r.id for r in train_recs]}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta=np.array(json.dumps(meta)), **arrays)
    write_bytes_atomic(job.path, buffer.getvalue())
    return str(job.path)


def read_trial(path: Path) -> dict:
    """A saved trial: its tests by variation ({variation: [TestResult]}), training curves and meta."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        tests: dict[str, list[TestResult]] = {}
        for j, (v, set_id) in enumerate(meta["tests"]):
            tests.setdefault(v, []).append(TestResult(set_id, *(z[f"{j}_{k}"] for k in (
                "truth_n", "lstm_n", "single_n", "stage_m", "loading", "stamp_s"))))
        curves = {name: {"train_mse": z[f"{name}_train_mse"], "val_mse": z[f"{name}_val_mse"]} for name in ("lstm", "single")}
    return {"tests": tests, "curves": curves, "meta": meta}


def table(trials: list[list[TestResult]], which: str = "lstm") -> dict:
    """Rows per test-set position (MSE, PSNR averaged over trials) and the average, as the seed's tables; the test
    forces' variance (N^2) and the MSE as a share of it."""
    mses = np.array([[mse_n2(t.truth_n, getattr(t, f"{which}_n")) for t in tests] for tests in trials])  # (trials, 4)
    rows = [{"test_set": k + 1, "mse": float(mses[:, k].mean()), "psnr_db": mean_psnr_db(mses[:, k])}
            for k in range(mses.shape[1])]
    force_var = float(np.var(np.concatenate([t.truth_n for tests in trials for t in tests])))
    return {"rows": rows, "mse": float(mses.mean()), "psnr_db": mean_psnr_db(mses.ravel()),
            "force_var_n2": force_var, "mse_of_var": float(mses.mean()) / force_var}  # MSE in N^2 grows with the
    # square of a material's forces: over the test forces' variance it compares materials and set-ups of other ranges


def hysteresis(results: list[TestResult], bins: int = 8) -> dict:
    """Loading against unloading at the same deformation: both networks' RMS error on pressing frames, in bins of
    the stage's travel where both directions have frames, and the truth's own gap between the directions."""
    truth, lstm, single, stage, loading = (np.concatenate([getattr(t, k) for t in results])
                                           for k in ("truth_n", "lstm_n", "single_n", "stage_m", "loading"))
    pressed = truth > 0.05  # in contact
    edges = np.quantile(stage[pressed], np.linspace(0, 1, bins + 1)) if pressed.any() else np.zeros(bins + 1)
    out: dict = {"bins": []}
    for direction, sel in (("loading", pressed & loading), ("unloading", pressed & ~loading)):
        out[direction] = {"frames": int(sel.sum()),
                          "lstm_rmse_n": float(np.sqrt(np.mean((lstm - truth)[sel] ** 2))) if sel.any() else None,
                          "single_rmse_n": float(np.sqrt(np.mean((single - truth)[sel] ** 2))) if sel.any() else None}
    for a, b in zip(edges[:-1], edges[1:]):
        in_bin = pressed & (stage >= a) & (stage <= b)
        up, down = in_bin & loading, in_bin & ~loading
        if up.sum() < 5 or down.sum() < 5:
            continue
        out["bins"].append({"stage_mm": [1e3 * a, 1e3 * b], "truth_gap_n": float(truth[up].mean() - truth[down].mean()),
                            "lstm_gap_n": float(lstm[up].mean() - lstm[down].mean()),
                            "single_gap_n": float(single[up].mean() - single[down].mean())})
    return out


def evaluate(data: Path, out: Path, cfg: EvalConfig, log: Log, materials: tuple[str, ...] = tuple(MATERIALS),
             engine: Engine | None = None) -> dict:
    """The whole protocol on a poke data set, each trial on a worker; a trial saved in OUT/trials by an earlier
    run of the same settings is kept (an interrupted evaluation resumes)."""
    dataset = PokeDataset(data)
    groups = list(materials)
    for name in materials:
        n = len(dataset.select(material=name, variation="normal"))
        if n < cfg.test_sets + cfg.val_sets + 1:
            raise ValueError(f"{data}: {n} {name} sets, the protocol needs {cfg.test_sets + cfg.val_sets + 1}")
    if VARIED in materials and all(len(dataset.select(material=VARIED, variation=v)) >= cfg.test_sets + cfg.val_sets + 1
                                   for v in VARIATIONS):
        groups.append("variations")
    jobs = [TrialJob(g, k, str(data), str(out), cfg) for g in groups for k in range(cfg.trials)]
    settings = out / "trials" / "settings.json"
    sets = hashlib.sha256("".join(sorted(e.id + e.sha256 for e in dataset.episodes)).encode()).hexdigest()
    wanted = json.dumps({"data": str(data), "sets": sets, "cfg": repr(replace(cfg, trials=0))})  # the sets themselves:
    # data collected again in the same place starts afresh; a trial's draw and training do not depend on how many
    # trials there are: asking for more keeps the finished ones
    if not settings.exists() or settings.read_text() != wanted:  # other settings: nothing earlier is kept
        for stale in (out / "trials").glob("*.npz") if (out / "trials").exists() else []:
            stale.unlink()
        settings.parent.mkdir(parents=True, exist_ok=True)
        settings.write_text(wanted)
    todo = [j for j in jobs if not j.path.exists()]
    log(f"eval lstm: {len(jobs) - len(todo)} of {len(jobs)} trials already in {out / 'trials'}; {len(todo)} to run")
    failed = []

    def on_done(d: Done) -> None:
        job = todo[d.index]
        if d.error is not None:
            failed.append(f"{job.group} trial {job.trial + 1}: {d.error}")
        log(f"[{d.index + 1}/{len(todo)}] {job.group} trial {job.trial + 1}: "
            f"{'FAILED ' + d.error if d.error else f'{d.wall_s:.0f} s'}")

    if todo:
        (engine or LocalEngine(1)).run(run_trial, todo, on_done)
    if failed:
        raise RuntimeError(f"{len(failed)} trials failed (run again to resume): {failed[0]}")
    return tables(groups, [read_trial(j.path) for j in jobs], jobs)


def tables(groups: list[str], trials: list[dict], jobs: list[TrialJob]) -> dict:
    """Every table of the report from the saved trials."""
    result: dict = {"materials": {}, "variations": {}, "raw": {}}
    for g in groups:
        mine = [t for t, j in zip(trials, jobs) if j.group == g]
        result["raw"][g] = mine
        if g == "variations":
            for v in VARIATIONS:
                tests = [t["tests"][v] for t in mine]
                result["variations"][v] = table(tests) | {"single_frame": table(tests, "single")}
            continue
        tests = [t["tests"]["normal"] for t in mine]
        result["materials"][g] = table(tests) | {"single_frame": table(tests, "single"),
                                                 "hysteresis": hysteresis([x for ts in tests for x in ts])}
    return result
