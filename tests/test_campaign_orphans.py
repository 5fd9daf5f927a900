"""A campaign's worker processes end with their parent, even one killed by a signal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# A parent that opens a 2-worker campaign, hands each worker a unit that would run for
# minutes, prints the workers' pids and waits.
PARENT = textwrap.dedent("""
    import os, sys, time
    from mergeproof.scenarios.campaign import campaign

    def pid_then_sleep(_: int) -> int:
        print(os.getpid(), flush=True)
        time.sleep(600)
        return 0

    if __name__ == "__main__":
        import __main__
        __main__.pid_then_sleep = pid_then_sleep
        with campaign(2) as pool:
            list(pool.map(pid_then_sleep, [0, 1]))
""")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_workers_exit_when_their_parent_is_killed(tmp_path: Path) -> None:
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env,
                            cwd=tmp_path)
    try:
        pids = [int(proc.stdout.readline()) for _ in range(2)]
        assert all(alive(p) for p in pids)
        proc.send_signal(signal.SIGKILL)  # no cleanup of any kind runs in the parent
        proc.wait(10)
        deadline = time.monotonic() + 15
        while any(alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(alive(p) for p in pids), "a worker outlived its parent"
    finally:
        proc.kill()
