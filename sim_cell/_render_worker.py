"""The camera stream's worker process: `python -m sim_cell._render_worker` (started by `sim_cell/camera_stream.py`)."""

import os
import signal
import sys


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the whole process group: the loop answers it and
    # closes the channel, which ends this process
    channel = os.dup(1)  # the frames go back on the process's stdout ...
    os.dup2(2, 1)  # ... and what PyBullet prints there as it loads goes to stderr, before it is imported
    try:
        from sim_cell.camera_stream import serve

        serve(channel)
    except Exception as err:  # noqa: BLE001 - one line: the loop says the worker is gone and renders on
        print(f"gripcell: camera worker: {type(err).__name__}: {err}", file=sys.stderr)
        raise SystemExit(1) from None


if __name__ == "__main__":
    main()
