"""A local sweep worker process: ``python -m hil.sweep.worker``, started by hil.sweep.local.

It reads one trial spec per line (JSON) on stdin and answers each with one result line (JSON) on its original
stdout, which it keeps for that alone (anything else printed goes to stderr, the worker's log file). It ends at the
end of its input. SIGTERM stops the trial in progress: the run ends its firmware processes by their PIDs and the
worker exits without answering. SIGINT is ignored (the sweep's own process handles Ctrl-C and stops the workers);
if the sweep's process dies, the kernel sends this one SIGTERM (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import sys
from types import FrameType
from typing import Any

from hil.sweep.trial import TrialStopped, run_trial

PR_SET_PDEATHSIG = 1  # prctl(2): the signal this process gets when its parent dies
EXIT_STOPPED = 3
MAX_TRIALS_PER_WORKER = 10_000_000  # bounds the read loop; the sweep starts a new worker long before


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: the run's clean-up must not be interrupted again
    raise TrialStopped("stopped by SIGTERM")


def main() -> int:
    protocol = os.fdopen(os.dup(1), "w", encoding="utf-8", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() == 1:  # the sweep died before prctl took effect
        return EXIT_STOPPED
    try:
        for _ in range(MAX_TRIALS_PER_WORKER):
            line = sys.stdin.readline()
            if not line:
                return 0
            spec: dict[str, Any] = json.loads(line)
            print(f"worker {os.getpid()}: trial {spec['id']} (seed {spec['seed']})", file=sys.stderr, flush=True)
            result = run_trial(spec)
            if result["error"]:
                print(f"worker {os.getpid()}: trial {spec['id']} failed: {result['error']}", file=sys.stderr,
                      flush=True)
            protocol.write(json.dumps(result) + "\n")
            protocol.flush()
    except TrialStopped:
        return EXIT_STOPPED
    return 0


if __name__ == "__main__":
    sys.exit(main())
