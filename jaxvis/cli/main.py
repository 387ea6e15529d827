"""The ``jaxvis`` command line: one module per command, each adding its parser (``add``)."""

from __future__ import annotations

import argparse
import sys

from jaxvis.batch import compile_cache
from jaxvis.cli import bench, demo, example, plan, report, sensitivity, study
from jaxvis.studies.results import StudyError

COMMANDS = (example, demo, study, plan, sensitivity, report, bench)
#: Commands that run without the persistent compilation cache: the benchmark times compilation.
UNCACHED = ("bench",)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jaxvis", description="Plan and batch-evaluate eye-in-hand robot "
                                     "motions that keep a target in the camera's view.")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add(sub)
    for name, p in sub.choices.items():
        if name not in UNCACHED:
            p.add_argument("--no-compile-cache", action="store_true",
                           help="compile every program anew instead of loading it from the compilation cache "
                                f"(default: {compile_cache.default_dir()}, or ${compile_cache.ENV}; 'off' turns it off)")
    args = parser.parse_args(argv)
    if args.command not in UNCACHED and not args.no_compile_cache:
        compile_cache.enable()
    try:
        return args.func(args)
    except (StudyError, ValueError) as e:  # ConfigError is a ValueError: bad input, no traceback
        print(f"jaxvis {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxvis {args.command}: interrupted; complete result files are kept (rerun with --resume)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
