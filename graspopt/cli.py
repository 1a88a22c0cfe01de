"""The ``graspopt`` command."""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="graspopt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="plan a grasp on the paper's hand and print a report")
    args = parser.parse_args(argv)
    if args.command == "demo":
        print("graspopt demo: not yet built")
    return 0


if __name__ == "__main__":
    sys.exit(main())
