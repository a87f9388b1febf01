"""The product speaks of the product alone: no tracked file mentions development sessions,
issue numbers or absolute paths of a particular machine (history belongs in git commit messages).

Every file that git tracks is read as text (binary files are skipped; in notebooks the embedded
images are skipped, their text outputs are checked)."""

import json
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Written so that this file does not match itself.
PATTERNS = {
    "development session": re.compile(r"\bsessions?[- ]?\d+[a-z]?\b|\bsessions? \d", re.IGNORECASE),
    "issue number": re.compile(r"\bissues? #?\d+\b|[(]issue\b|\bthe issue[']s\b", re.IGNORECASE),
    "file named by session": re.compile(r"_s\d+[a-z]?\.(?:json|npz|png|txt)\b"),
    "machine path": re.compile(r"/(?:work|root|tmp)/|/(?:home|Users)/\w+"),
}


def tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.decode().split("\0") if p and os.path.isfile(os.path.join(ROOT, p))]


def text_lines(path: str, root: str = ROOT) -> list[str] | None:
    """The file's lines, or None for a binary file. Notebook images are blanked (their base64
    text could match a pattern by chance); line numbers stay those of the file."""
    with open(os.path.join(root, path), "rb") as fh:
        raw = fh.read()
    if b"\0" in raw[:8192]:
        return None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return None
    lines = text.splitlines()
    if path.endswith(".ipynb"):
        image = re.compile(r'^\s*"image/[\w+.-]+": ')
        lines = ["" if image.match(line) else line for line in lines]
    return lines


def findings(paths, root: str = ROOT) -> list[str]:
    hits = []
    for path in paths:
        lines = text_lines(path, root)
        if lines is None:
            continue
        for n, line in enumerate(lines, 1):
            for what, pattern in PATTERNS.items():
                m = pattern.search(line)
                if m:
                    hits.append(f"{path}:{n}: {what}: {m.group(0)!r} in {line.strip()[:120]!r}")
    return hits


def test_the_patterns_catch_what_they_are_for():
    # "~" keeps this file's own text clean; it is removed before matching
    samples = {
        "development session": ["measured in ses~sion 9", "Ses~sion-10 defaults", "ses~sions 7 and 8"],
        "issue number": ["(is~sue 7)", "Is~sue 4's note", "is~sue #12", "the is~sue's targets"],
        "file named by session": ["benchmarks/bench_solve_s~10.json", "profile_ip_N150_s~9b.json"],
        "machine path": ["/wo~rk/notes/x.json", "/ro~ot/.cache", "/tm~p/s12/a", "/tm~p/aware/solution.json", "/ho~me/alice/x"],
    }
    samples = {what: [t.replace("~", "") for t in texts] for what, texts in samples.items()}
    for what, texts in samples.items():
        for text in texts:
            assert PATTERNS[what].search(text), (what, text)
    for text in ["a session of use", "tissue 3", "this issue of the paper", "~/.cache/jaxwaiter", "N = 150, s = 10",
                 "bench_solve_2026-12-15_295bf8f.json", "x_s1 = 2"]:
        assert not any(p.search(text) for p in PATTERNS.values()), text


def test_notebook_images_are_skipped_but_text_outputs_are_read(tmp_path):
    nb = {"cells": [{"cell_type": "code", "outputs": [
        {"output_type": "display_data", "data": {"image/png": "AAAA/wo~rk/AAAA".replace("~", "")}},
        {"output_type": "stream", "name": "stdout", "text": ["file /wo~rk/main/x.toml\n".replace("~", "")]},
    ]}]}
    (tmp_path / "n.ipynb").write_text(json.dumps(nb, indent=1))
    hits = findings(["n.ipynb"], root=str(tmp_path))
    assert len(hits) == 1 and "x.toml" in hits[0], hits


def test_no_tracked_file_mentions_sessions_issues_or_machine_paths():
    hits = findings(tracked_files())
    assert not hits, "development text in tracked files (move history to commit messages):\n" + "\n".join(hits)
