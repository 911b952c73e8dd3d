"""``python -m services.record``: the recorder as a service (``zencomp up --record``)."""

from __future__ import annotations

import argparse
import sys

from services.record.commands import add_record_args, run_record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.record",
                                     description="record key expressions to an MCAP file")
    add_record_args(parser)
    argv = sys.argv[1:] if argv is None else argv
    return run_record(parser.parse_args(argv), ["record", *argv])


if __name__ == "__main__":
    raise SystemExit(main())
