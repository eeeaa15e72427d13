"""The command line, scenarios, the loop, recording, evaluation."""
