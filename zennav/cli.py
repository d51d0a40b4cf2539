"""The `zennav` command: one entry point, one subcommand per job.

Bad arguments or files print one line on stderr and exit 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from common.config import ConfigError
from common.maps.errors import MapFormatError
from zennav.errors import CliError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse prints usage plus the message; we keep the one line the contract asks for.
        raise CliError(f"{message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    from zennav import (
        defaults_cmd,
        goal_cmd,
        info_cmd,
        record_cmd,
        recover_cmd,
        replay_cmd,
        router_cmd,
        security_cmd,
        status_cmd,
        topics_cmd,
        up_cmd,
        vehicle_cmd,
        view_cmd,
    )
    from zennav.lab import bench, experiments, plan_cmd, simulate_cmd

    parser = _Parser(prog="zennav", description="Improved A* + DWA navigation stack.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    plan_cmd.add_parser(sub)
    experiments.add_parser(sub)
    bench.add_parser(sub)
    simulate_cmd.add_parser(sub)
    defaults_cmd.add_parser(sub)
    up_cmd.add_parser(sub)
    status_cmd.add_parser(sub)
    goal_cmd.add_parser(sub)
    topics_cmd.add_parser(sub)
    info_cmd.add_parser(sub)
    record_cmd.add_parser(sub)
    recover_cmd.add_parser(sub)
    vehicle_cmd.add_parser(sub)
    view_cmd.add_parser(sub)
    replay_cmd.add_parser(sub)
    security_cmd.add_parser(sub)
    router_cmd.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        code: int = args.func(args)
        return code
    except (CliError, MapFormatError, ConfigError) as exc:
        print(f"zennav: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output path that cannot be written, a vanished input
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"zennav: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("zennav: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    # Run as ``python -m zennav.cli``: hand over to the package's own module so that the
    # exception classes caught above are the ones the subcommands raise.
    from zennav.cli import main as package_main

    sys.exit(package_main())
