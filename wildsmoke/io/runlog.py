"""Per-rule logging for the stage scripts: stderr, progress bars and messages go to the log."""

import logging
import os
import sys

import tqdm


def start(log_path: str | os.PathLike, stage: str) -> logging.Logger:
    """Send stderr (and so tqdm and tracebacks) to ``log_path``; return the stage's logger.

    A ValueError (bad input: the message names the file and what was expected) ends the
    script with that one line, on the terminal and in the log; other errors keep their traceback.
    """
    os.makedirs(os.path.dirname(os.path.abspath(log_path)), exist_ok=True)
    terminal = sys.stderr
    sys.stderr = open(log_path, "w", buffering=1)
    logging.basicConfig(stream=sys.stderr, level=logging.INFO, format="%(asctime)s %(name)s %(message)s", force=True)

    def report(kind, error, trace):
        if issubclass(kind, ValueError):
            line = f"wildsmoke {stage}: error: {error}\n"
            sys.stderr.write(line)
            terminal.write(line)
            return  # the interpreter still exits with status 1
        sys.__excepthook__(kind, error, trace)

    sys.excepthook = report
    return logging.getLogger(f"wildsmoke.{stage}")


def progress(total: int, description: str) -> tqdm.tqdm:
    """A progress bar on the log (stderr), updated at most every 2 s."""
    return tqdm.tqdm(total=total, desc=description, file=sys.stderr, mininterval=2.0)


def set_threads(threads: int) -> None:
    """Use exactly the rule's threads in torch and OpenCV (oversubscription is the main slowdown)."""
    import cv2
    import torch

    torch.set_num_threads(max(1, threads))
    cv2.setNumThreads(max(1, threads))
