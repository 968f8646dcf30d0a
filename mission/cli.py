"""The ``mission`` command: a thin layer over the library. Errors are one line on stderr and a non-zero exit."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from mavshared.errors import MissionError
from mission.commands import demo, flight, outputs, plan, upload


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mission", description="Plan, fly and review UAV crane inspections.")
    sub = parser.add_subparsers(dest="command", required=True)
    # in the order `mission --help` lists them
    plan.register(sub)
    upload.add_upload(sub)
    flight.add_fly(sub)
    upload.add_signing_setup(sub)
    demo.add_demo(sub)
    outputs.register(sub)
    return parser


def _terminate(signum, frame):
    """SIGTERM (a supervisor, systemd, `kill`) stops a flight as Ctrl-C does: the vehicle holds, the log is kept."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except MissionError as exc:
        print(f"mission: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("mission: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
