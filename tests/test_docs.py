"""The documentation matches the product: the command-line reference names every command and
option of the parser, and every file under benchmarks/ or scripts/ that the docs name exists."""

import argparse
import glob
import os
import re

import pytest

from jaxwaiter.cli import build_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _read(rel):
    with open(os.path.join(ROOT, rel)) as fh:
        return fh.read()


def _commands():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_cli_reference_names_every_command_and_option():
    text = _read("docs/cli.md")
    missing = []
    for name, parser in _commands().items():
        section = re.search(rf"^## `jaxwaiter {name}`$(.*?)(?=^## |\Z)", text, re.M | re.S)
        if section is None:
            missing.append(f"command {name}")
            continue
        for action in parser._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help") and f"`{opt}" not in section.group(1):
                    missing.append(f"{name} {opt}")
    assert not missing, f"docs/cli.md lacks: {missing}"


def test_cli_reference_tables_are_generated_from_the_parser():
    """docs/cli.md's option tables are what scripts/make_cli_reference.py makes of the parser."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "make_cli_reference.py"), "--check"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


DOCS = ["README.md", *sorted(os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "docs", "*.md")))]


@pytest.mark.parametrize("doc", DOCS)
def test_files_named_in_the_docs_exist(doc):
    text = _read(doc)
    named = set(re.findall(r"\b((?:benchmarks|scripts|notebooks)/[\w./-]*\w)", text))
    # a bare file name in a table of docs/benchmarks.md lives in benchmarks/
    if doc == os.path.join("docs", "benchmarks.md"):
        named |= {f"benchmarks/{m}" for m in re.findall(r"`([\w-]+\.(?:json|npz))`", text)}
    missing = sorted(p for p in named if not glob.glob(os.path.join(ROOT, p)))
    assert not missing, f"{doc} names files that do not exist: {missing}"
