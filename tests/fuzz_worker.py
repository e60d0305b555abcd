"""A worker process for the fuzz tests: runs CLI commands one after another, each in
this process under a memory limit and an alarm, and answers one JSON line per command.

Started by ``tests/test_fuzz.py``; not a test module.  Each stdin line is a JSON list
of CLI arguments; each answer is ``{"rc": ..., "stderr": ..., "error": ...}`` where
``error`` is the traceback of anything that escaped ``crowdcage_app.cli.main``.
"""

import contextlib
import io
import json
import resource
import signal
import sys
import traceback

MEMORY_BYTES = 2 * 2**30
SECONDS = 30


def _timeout(signum, frame):
    raise TimeoutError(f"a fuzz case ran longer than {SECONDS} s")


def main() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))
    signal.signal(signal.SIGALRM, _timeout)
    from crowdcage_app.cli import main as cli

    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        argv = json.loads(line)
        err, out, error, rc = io.StringIO(), io.StringIO(), None, None
        signal.alarm(SECONDS)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                rc = cli(argv)
        except BaseException:  # noqa: BLE001 - reporting it is the point
            error = traceback.format_exc()
        finally:
            signal.alarm(0)
        print(json.dumps({"rc": rc, "stderr": err.getvalue(), "error": error}), flush=True)


if __name__ == "__main__":
    main()
