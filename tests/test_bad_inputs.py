"""The malformed-input corpus (issue 13, build 3): every bad scene in tests/bad_scenes/ and every bad argument
exits with status 2, names the key or argument in its message, prints no traceback and writes nothing.

Most cases run in-process through ``dynsim.cli.main`` (an exception escaping it is a traceback); a handful
run as real subprocesses to check the exit status and stderr of the installed entry point as a user sees it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dynsim.cli import main

CORPUS = Path(__file__).parent / "bad_scenes"


def _manifest() -> list[tuple[str, str, str]]:
    rows = []
    for line in (CORPUS / "MANIFEST.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, key, words = (part.strip() for part in line.split("|"))
            rows.append((name, key, words))
    return rows


CASES = _manifest()


def run_main(argv: list[str], capsys) -> tuple[int, str]:
    """``dynsim argv`` in-process: (exit status, stderr). Any exception but SystemExit fails the test."""
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        status = exc.code
    err = capsys.readouterr().err
    return status, err


def assert_clean(status: int, err: str, key: str, words: str = "") -> None:
    assert status == 2, err
    assert "Traceback" not in err, err
    assert key in err, err
    assert words in err, err


def test_corpus_is_complete_and_large():
    files = sorted(p.name for p in CORPUS.iterdir() if p.name != "MANIFEST.txt")
    assert sorted(name for name, _, _ in CASES) == files, "MANIFEST.txt and tests/bad_scenes/ disagree"
    assert len(files) >= 60
    assert any(not (CORPUS / f).read_bytes() for f in files)  # an empty file
    assert any(f.endswith(".json") for f in files)
    undecodable = 0
    for f in files:
        try:
            (CORPUS / f).read_bytes().decode("utf-8")
        except UnicodeDecodeError:
            undecodable += 1
    assert undecodable >= 3


@pytest.mark.parametrize("name, key, words", CASES, ids=[c[0] for c in CASES])
def test_bad_scene_exits_2_names_the_key_and_writes_nothing(tmp_path, capsys, name, key, words):
    out = tmp_path / "out"
    status, err = run_main(["run", str(CORPUS / name), "--out", str(out)], capsys)
    assert_clean(status, err, key, words)
    assert list(tmp_path.iterdir()) == []  # no output and no temporary directory beside it


SUBPROCESS_CASES = ["file_latin1_comment.toml", "drive_function_raises.toml", "outputs_quantity_misspelt.toml",
                    "load_clamp_with_history.toml", "analysis_bias_beyond_instability.toml"]


@pytest.mark.parametrize("name", SUBPROCESS_CASES)
def test_bad_scene_through_a_real_process(tmp_path, name):
    key, words = {n: (k, w) for n, k, w in CASES}[name]
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "run", str(CORPUS / name), "--out", str(out)],
                       capture_output=True, text=True)
    assert_clean(p.returncode, p.stderr, key, words)
    assert p.stdout == ""
    assert list(tmp_path.iterdir()) == []


# -- bad arguments (issue 13 items 4 and 5) ------------------------------------------------------------------
def _arg_cases(tmp: Path) -> list[tuple[str, list[str], str, str]]:
    existing = tmp / "existing.txt"
    existing.write_text("not a directory\n")
    foreign = tmp / "notes"
    foreign.mkdir()
    (foreign / "my_notes.txt").write_text("keep me\n")
    return [
        ("empty --out", ["run", "seed_emi", "--out", ""], "--out", "not empty"),
        ("--out is a file", ["run", "seed_emi", "--out", str(existing)], "--out", "existing file"),
        ("--out below a file", ["run", "seed_emi", "--out", str(existing / "sub")], "--out", "is a file"),
        ("--out cannot be created", ["run", "seed_emi", "--out", "/proc/dynsim_out"], "--out", "cannot"),
        ("--out holds foreign files", ["run", "seed_emi", "--out", str(foreign)], "--out", "my_notes.txt"),
        ("netlist -o cannot be created", ["netlist", "vhb_sine", "-o", "/proc/dynsim.cir"], "--output", "cannot"),
        ("netlist -o is a directory", ["netlist", "vhb_sine", "-o", str(foreign)], "--output", "directory"),
        ("netlist -o empty", ["netlist", "vhb_sine", "-o", ""], "--output", "not empty"),
        ("misspelt built-in", ["run", "vhb_stp", "--out", str(tmp / "o")], "vhb_stp", "did you mean 'vhb_step'"),
        ("missing scene file", ["run", str(tmp / "nope.toml"), "--out", str(tmp / "o")], "(file)", "readable"),
        ("negative timeout", ["crosscheck", "vhb_sine", "--out", str(tmp / "o"), "--timeout", "-1"], "--timeout",
         "0 < value"),
        ("text timeout", ["crosscheck", "vhb_sine", "--out", str(tmp / "o"), "--timeout", "soon"], "--timeout",
         "seconds"),
        ("crosscheck a quasistatic scene", ["crosscheck", "seed_emi", "--out", str(tmp / "o")], "analysis.kind",
         "crosscheck compares transients"),
    ]


def test_bad_arguments_exit_2_and_write_nothing(tmp_path, capsys):
    for what, argv, name, words in _arg_cases(tmp_path):
        before = sorted(str(p) for p in tmp_path.rglob("*"))
        status, err = run_main(argv, capsys)
        assert_clean(status, err, name, words)
        assert sorted(str(p) for p in tmp_path.rglob("*")) == before, what
    assert (tmp_path / "notes" / "my_notes.txt").read_text() == "keep me\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_unwritable_out_exits_2_before_solving(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        status, err = run_main(["run", "vhb_step", "--out", str(locked / "out")], capsys)
        assert_clean(status, err, "--out", "cannot write")
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o700)
