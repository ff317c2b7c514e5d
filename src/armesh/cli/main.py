"""The `armesh` command line. Errors print one line and exit with status 2."""

from __future__ import annotations

import argparse
import sys

from armesh.cli import apps, geometry, model, tokens
from armesh.cli.common import EXIT_BAD_INPUT


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="armesh", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (geometry, tokens, model, apps):
        group.add_parsers(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, OSError) as exc:  # CLIError, MeshError, PSCError, TokenError, ...
        name = " ".join(filter(None, (args.command, getattr(args, "bpe_command", None))))
        print(f"armesh {name}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("armesh: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
