"""Run many ``usv-guidance`` command lines, each in its own forked process, cheaply.

Starting a fresh interpreter costs ~0.3 s of CPU (numpy, pymavlink); the bad-input matrix has
hundreds of cases. This script imports the CLI once, then forks one child per case: the child
changes to the case's directory and environment, points fds 1 and 2 at files, and runs
``usv_guidance.cli.main`` exactly as the console script does (an uncaught exception prints its
traceback and exits 1, as the interpreter would). The parent waits with a deadline and kills a
child that overruns it. Input (stdin): a JSON list of {argv, cwd, env, timeout_s}; output
(stdout): a JSON list of {returncode (null on timeout), stdout, stderr}.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import tempfile
import time
import traceback


def _child(case: dict, out_path: str, err_path: str) -> None:
    try:
        os.chdir(case["cwd"])
        os.environ.update(case["env"])
        for fd, path in ((1, out_path), (2, err_path)):
            f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            os.dup2(f, fd)
            os.close(f)
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        from usv_guidance.cli import main

        try:
            code = main(case["argv"])
        except SystemExit as exc:  # argparse, or a command's own exit
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:  # noqa: BLE001 - what the interpreter would print
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(locals().get("code", 70) or 0)


def _wait(pid: int, timeout_s: float) -> int | None:
    deadline = time.monotonic() + timeout_s
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return None
        time.sleep(0.002)


def main() -> None:
    cases = json.load(sys.stdin)
    from usv_guidance.cli import build_parser

    build_parser()  # import every command module once, before forking
    # and what commands import lazily (figures), so that each child starts warm
    for name in ("matplotlib", "usv_guidance.cli.figures"):
        with contextlib.suppress(ImportError):
            __import__(name)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, case in enumerate(cases):
            out_path, err_path = f"{tmp}/{i}.out", f"{tmp}/{i}.err"
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                _child(case, out_path, err_path)
            code = _wait(pid, case["timeout_s"])
            with open(out_path, encoding="utf-8", errors="replace") as f:
                out = f.read()
            with open(err_path, encoding="utf-8", errors="replace") as f:
                err = f.read()
            results.append({"returncode": code, "stdout": out, "stderr": err})
    json.dump(results, sys.stdout)


if __name__ == "__main__":
    main()
