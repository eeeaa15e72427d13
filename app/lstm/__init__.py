"""The image-sequence force estimator (seed 002): the poke station's data, the LSTM's training and its evaluation."""
