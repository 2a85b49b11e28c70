"""Shared helpers: the `pegq` binary these tests compare against (tests/python_package.rs
sets PEGQ_BIN to the one cargo built; by hand: PEGQ_BIN=target/release/pegq pytest python/tests)."""

import csv
import os
import subprocess

import pytest


@pytest.fixture(scope="session")
def pegq_bin():
    path = os.environ.get("PEGQ_BIN")
    if not path or not os.access(path, os.X_OK):
        raise RuntimeError("set PEGQ_BIN to the pegq binary (cargo build --release; target/release/pegq)")
    return path


def run(binary, *args):
    done = subprocess.run([binary, *args], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"pegq {' '.join(args)} failed: {done.stderr}"
    return done.stdout


def eval_games(binary, tmp_path, method, *args):
    """Every game of `pegq eval --methods METHOD ARGS` as (outcome, stages, final_time)."""
    out = tmp_path / f"{method}-games.csv"
    run(binary, "eval", "--methods", method, "--quiet", "--episodes-csv", str(out), *args)
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    return [(r[f"{method}_outcome"], int(r[f"{method}_stages"]), float(r[f"{method}_final_time"])) for r in rows]
