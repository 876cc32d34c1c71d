"""Behaviour unchanged: the outputs of tests/golden.py equal, bit for bit, those of the reference
commit (the last that re-recorded tests/golden/digests.json) run on this machine (see golden.py:
bit-identity holds per machine and library set, so the reference is recomputed, once, here)."""

import json
import subprocess

import golden
import pytest


def test_outputs_equal_the_reference_commits(tmp_path):
    try:
        commit = golden.reference_commit()
        head = golden._git("rev-parse", "HEAD")
        edited = golden._git("status", "--porcelain", "--", str(golden.DIGESTS.relative_to(golden.ROOT)))
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: no reference commit to run")
    if commit == head or edited:  # this tree re-records the behaviour: compare with what it recorded
        recorded_on = golden.PLATFORM.read_text().strip() if golden.PLATFORM.is_file() else ""
        if recorded_on != golden.platform_key():
            pytest.skip("this tree re-recorded the golden digests on another machine: nothing here to compare with")
        expected = json.loads(golden.DIGESTS.read_text())
    else:
        expected = golden.reference_digests(commit, tmp_path)
    got = golden.digests(tmp_path)
    assert sorted(got) == sorted(expected)
    changed = sorted(name for name in expected if got[name] != expected[name])
    assert not changed, f"outputs changed against {commit[:12]}: {changed}"
