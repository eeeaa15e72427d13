"""Force from a camera's image sequence alone: the stacked-LSTM estimator of seed 002 (Fig. 1, Table 2).

    camera frame (H, W, 3) uint8
      -> centre square crop (half the shorter side)        preprocess.prepare_frame
      -> grey, 20 x 20 px (area filter)
      -> histogram equalisation, / 255, flattened to 400
      -> window of the last 40 frames (no estimate before) runtime.LSTMEstimator
      -> LSTM 10 units -> LSTM 5 units (zero state at the window's first frame)
      -> element-wise mean over the 40 steps (late fusion)
      -> FC 10, ELU -> dropout (keep 0.9, training only) -> FC 10, ELU -> linear 1 -> force (N)

The runtime side (this package's exports: preprocessing, the numpy forward pass, the weight files, the PSNR) needs
numpy and OpenCV only. The torch network (`perception.force.lstm.model`) and its training
(`perception.force.lstm.train`) are imported by name, never from here.
"""

from perception.force.lstm.config import PRESETS, LSTMConfig, preset
from perception.force.lstm.metrics import mean_psnr_db, mse_n2, psnr_db
from perception.force.lstm.preprocess import LSTMPreprocess, prepare_frame, prepare_sequence
from perception.force.lstm.runtime import LSTMEstimator, LSTMWeights, load_weights

__all__ = ["PRESETS", "LSTMConfig", "LSTMEstimator", "LSTMPreprocess", "LSTMWeights", "load_weights", "mean_psnr_db",
           "mse_n2", "preset", "prepare_frame", "prepare_sequence", "psnr_db"]
