"""Regenerate the option tables of docs/cli.md from the command's argument parser.

Each command's section keeps its prose and examples (everything above its table); the table is
written anew from ``jaxwaiter.cli.build_parser()``, so the reference cannot drift from the
command. A command without a section gets one with its help text. Run after changing an option:

    python scripts/make_cli_reference.py            # rewrites docs/cli.md
    python scripts/make_cli_reference.py --check    # exit 1 if docs/cli.md is out of date
"""

from __future__ import annotations

import argparse
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DOC = os.path.join(ROOT, "docs", "cli.md")


def _table(parser: argparse.ArgumentParser) -> str:
    rows = ["| argument | default | meaning |", "| --- | --- | --- |"]
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        if a.option_strings:
            name = a.option_strings[-1] if a.option_strings[-1].startswith("--") else a.option_strings[0]
            arg = f"`{name}`" if a.nargs == 0 else f"`{name} {a.metavar or a.dest.upper()}`"
            if a.choices and a.nargs != 0:
                arg = f"`{name} {{{','.join(map(str, a.choices))}}}`"
        else:
            arg = f"`{(a.metavar or a.dest).upper()}`"
        if a.required and a.option_strings:
            default = "required"
        elif a.nargs == 0 or a.default in (None, [], False, 0) or a.default is argparse.SUPPRESS:
            default = ""
        else:
            default = f"`{a.default}`"
        meaning = (a.help or "").replace("|", "\\|")
        rows.append(f"| {arg} | {default} | {meaning} |")
    return "\n".join(rows) + "\n"


def render(text: str) -> str:
    from jaxwaiter.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    head, *sections = re.split(r"(?m)^(?=## `jaxwaiter )", text)
    by_name = {re.match(r"## `jaxwaiter (\w+)`", s).group(1): s for s in sections}
    out = [head]
    for name, parser in sub.choices.items():
        old = by_name.get(name, f"## `jaxwaiter {name}`\n\n{(helps.get(name) or '').capitalize()}.\n\n")
        prose = re.split(r"(?m)^\| argument \| default \| meaning \|$", old)[0].rstrip() + "\n\n"
        out.append(prose + _table(parser) + "\n")
    return "".join(out).rstrip() + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/cli.md is out of date, write nothing")
    args = ap.parse_args(argv)
    with open(DOC) as fh:
        text = fh.read()
    new = render(text)
    if args.check:
        if new != text:
            print("docs/cli.md is out of date: python scripts/make_cli_reference.py", file=sys.stderr)
            return 1
        return 0
    with open(DOC, "w") as fh:
        fh.write(new)
    print(f"wrote {os.path.relpath(DOC, ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
