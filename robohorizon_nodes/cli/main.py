"""``robohorizon <verb>``: one command per job, each verb in its own module under ``robohorizon_nodes.cli``."""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import sys

# verb -> module; modules are imported only when their verb runs (torch/pybullet stay out of `--help`).
VERBS = {
    "doctor": "doctor",
    "tasks": "tasks",
    "demos": "demos",
    "contact-sheet": "contact_sheet",
    "reward": "reward",
    "pretrain": "pretrain",
    "train": "train",
    "curves": "curves",
    "sweep": "sweep",
    "eval": "eval",
    "table": "table",
}


def _summary(module_name: str) -> str:
    """First docstring line of a verb module, read without importing it (keeps ``--help`` instant)."""
    spec = importlib.util.find_spec(f"robohorizon_nodes.cli.{module_name}")
    if spec is None or not spec.origin:
        return "(not installed)"
    with open(spec.origin) as f:
        doc = ast.get_docstring(ast.parse(f.read())) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robohorizon",
        description="RoboHorizon: the Recognize-Sense-Plan-Act pipeline (LLM rewards, key-horizon multi-view "
                    "MAE, world model, actor-critic) as a ROS 2 graph. Each verb has its own --help.")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for verb, module_name in VERBS.items():
        sub.add_parser(verb, help=_summary(module_name), add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in VERBS:
        parser = build_parser()
        if argv and argv[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"robohorizon: unknown verb {argv[0]!r}; choose from {', '.join(VERBS)}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    verb, rest = argv[0], argv[1:]
    module = importlib.import_module(f"robohorizon_nodes.cli.{VERBS[verb]}")
    doc = (module.__doc__ or "").strip()
    verb_parser = argparse.ArgumentParser(prog=f"robohorizon {verb}", description=doc,
                                          formatter_class=argparse.RawDescriptionHelpFormatter)
    module.add_arguments(verb_parser)
    args = verb_parser.parse_args(rest)
    from robohorizon_nodes.config import ConfigError
    from robohorizon_nodes.sim.tasks import UnknownTaskError

    try:
        return int(module.run(args) or 0)
    except (ConfigError, UnknownTaskError) as exc:  # bad config, override or task name: one line, usage error
        print(f"robohorizon {verb}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"robohorizon {verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
