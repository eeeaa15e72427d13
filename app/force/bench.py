"""`gripcell bench force`: OriGripNet's latency per frame at batch 1, per preset and runtime.

Each preset runs the whole per-frame path: the joint network, then the force network on the
image, the pressure and J-hat. Runtimes: eager torch (1 and 2 threads) and ONNX Runtime (1 and 2
threads) on one exported graph of both networks (`gripcell export force` writes the shipped ones).
Latency does not depend on the weights, so the `paper` preset is
timed on freshly initialised networks. The image-sequence LSTM (seed 002) is timed the same way per camera frame in
the loop's runtime (numpy): the frame's preparation (crop, 20 x 20 grey, equalisation) and the estimate over the
last 40 frames.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np
import torch

from app.machine import machine
from perception.force.export import export_graph
from perception.force.nets import PRESETS, ForceNet, JointNet, Variant
from perception.force.origripnet import onnx_session

SEED_MS = 26.1  # OriGripNet on a Titan V (seed 000, Table I)


def median_ms(fn: Callable[[], object], budget_s: float = 3.0, min_runs: int = 20) -> float:
    """Median milliseconds per call after a warm-up."""
    for _ in range(5):
        fn()
    times = []
    start = time.perf_counter()
    while len(times) < min_runs or time.perf_counter() - start < budget_s:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
        if len(times) >= 400:
            break
    return float(np.median(times) * 1000.0)


def _nets(preset_name: str, keypoints: int = 8) -> tuple[JointNet, ForceNet]:
    torch.manual_seed(0)
    joints = JointNet(preset_name, keypoints).eval()
    force = ForceNet(Variant.parse("img+p+j"), preset_name, keypoints).eval()
    return joints, force


def _torch_runner(joints: JointNet, force: ForceNet, px: int) -> Callable[[], object]:
    image = torch.zeros(1, px, px, 3, dtype=torch.uint8)
    pressure = torch.zeros(1)

    @torch.no_grad()
    def run() -> object:
        return force(image, pressure, joints(image))

    return run


def _onnx_runner(joints: JointNet, force: ForceNet, px: int, threads: int) -> Callable[[], object]:
    session = onnx_session(export_graph(joints, force), threads, spin=True)
    feed = {"image": np.zeros((1, px, px, 3), np.uint8), "pressure": np.zeros(1, np.float32)}
    return lambda: session.run(None, feed)


def bench(log: Callable[[str], None] = lambda s: print(s, file=sys.stderr)) -> dict:
    """Latency (ms per frame) of every preset on every runtime; each preset's best runtime. A progress line per
    preset and runtime goes to `log` (each takes a few seconds)."""
    report: dict = {"machine": machine(), "seed_ms_titan_v": SEED_MS, "presets": {}}
    steps, done, start = len(PRESETS) * 4, 0, time.perf_counter()
    for name, preset in PRESETS.items():
        joints, force = _nets(name)
        runtimes = {}
        for runtime, threads in (("torch-eager", 1), ("torch-eager", 2), ("onnxruntime", 1), ("onnxruntime", 2)):
            if runtime == "torch-eager":
                torch.set_num_threads(threads)
                ms = median_ms(_torch_runner(joints, force, preset.image_px))
            else:
                ms = median_ms(_onnx_runner(joints, force, preset.image_px, threads))
            runtimes[f"{runtime}-{threads}t"] = ms
            done += 1
            log(f"[{done}/{steps}] {name} on {runtime}, {threads} thread(s): {ms:.2f} ms per frame "
                f"({time.perf_counter() - start:.0f} s)")
        best = min(runtimes, key=runtimes.get)
        report["presets"][name] = {"ms_per_frame": runtimes[best], "runtime": best, "runtimes": runtimes,
                                   "image_px": preset.image_px,
                                   "parameters": sum(p.numel() for p in joints.parameters()) +
                                   sum(p.numel() for p in force.parameters())}
    torch.set_num_threads(2)
    report["lstm"] = lstm_step_ms()
    report["lstm_wrist"] = lstm_step_ms("wrist")  # the loop's `lstm` force source
    for key in ("lstm", "lstm_wrist"):
        log(f"LSTM (seed 002, preset {report[key]['preset']}) per camera frame: {report[key]['ms_per_step']:.2f} ms "
            f"(preparing the frame {report[key]['prepare_ms']:.2f} ms)")
    return report


def lstm_step_ms(preset: str = "seed") -> dict:
    """The LSTM estimator's time per camera frame (ms): `push` of a 128 px frame with a full window, and the share
    of it the frame's preparation takes; fresh weights of a preset (time does not depend on their values): the seed's,
    or `wrist`, the loop's `lstm` source's."""
    from perception.force.lstm.config import PRESETS as LSTM_PRESETS
    from perception.force.lstm.model import LSTMForceNet, weights_of
    from perception.force.lstm.preprocess import prepare_frame
    from perception.force.lstm.runtime import LSTMEstimator

    cfg = LSTM_PRESETS[preset]
    estimator = LSTMEstimator(weights_of(LSTMForceNet(cfg)), cfg)
    frame = np.random.default_rng(0).integers(0, 256, (128, 128, 3), dtype=np.uint8)
    for _ in range(cfg.steps):
        estimator.push(frame)
    return {"ms_per_step": median_ms(lambda: estimator.push(frame)),
            "prepare_ms": median_ms(lambda: prepare_frame(frame, cfg.preprocess)), "steps": cfg.steps,
            "runtime": "numpy", "parameters": sum(p.size for p in estimator.weights.arrays().values()), "preset": preset}


def print_table(report: dict) -> None:
    print(f"OriGripNet (joint + force network) per frame at batch 1, on {report['machine']}:")
    names = list(next(iter(report["presets"].values()))["runtimes"])
    print(f"  {'preset':<9}" + "".join(f"{n:>20}" for n in names) + f"{'best':>22}")
    for preset, row in report["presets"].items():
        cells = "".join(f"{row['runtimes'][n]:>17.2f} ms" for n in names)
        print(f"  {preset:<9}{cells}   {row['ms_per_frame']:.2f} ms ({row['runtime']})")
    print(f"  the seed's OriGripNet: {report['seed_ms_titan_v']} ms on a Titan V GPU")
    for key, what in (("lstm", "the seed's Table 2"), ("lstm_wrist", "the loop's lstm source, the whole frame at 32 px")):
        lstm = report[key]
        print(f"The image-sequence LSTM (seed 002; {what}) per camera frame, {lstm['steps']} frames a window, "
              f"{lstm['runtime']}: {lstm['ms_per_step']:.2f} ms (preparing the frame {lstm['prepare_ms']:.2f} ms), "
              f"{lstm['parameters']} parameters")
