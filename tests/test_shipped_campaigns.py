"""Every shipped campaign runs end to end, typed as a user types it: ``./scripts/wc run NAME --out DIR``.

Each entry of ``wc-campaign list`` runs its real spec (no reduced size) through the real
command line in a fresh process, with the progress bar (drawn as on a terminal) and with
``--quiet``: exit code 0, every output the manifest lists present with its checksum and row
count, and ``report.html`` beside them. This tier is what caught ``run tune`` ending with
``done=466.0: must be in [0, total=465.0]`` after minutes of work (issue 18).

Slow: each campaign takes seconds to minutes (the paper and the tune campaigns the longest).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from campaigns.registry import shipped_campaigns

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
WC = ROOT / "scripts" / "wc"
SHIPPED = sorted(shipped_campaigns())
TIMEOUT_S = 3600
"""A run that takes longer than this is a hang, not a slow machine (the longest takes minutes)."""


def _wc(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(WC), *args], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S,
                          env=env, check=False)


def test_the_tier_covers_every_listed_campaign():
    listed = _wc("list")
    assert listed.returncode == 0, listed.stderr
    assert sorted(line.split()[0] for line in listed.stdout.splitlines() if line.strip()) == SHIPPED


def _check_outputs(out: Path, name: str) -> None:
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["campaign"] == name and manifest["status"] == "complete"
    assert "results.csv" in manifest["files"]
    for rel, entry in manifest["files"].items():
        path = out / rel
        assert hashlib.sha256(path.read_bytes()).hexdigest() == entry["sha256"], rel
        if rel.endswith(".csv"):
            assert len(pd.read_csv(path)) == entry["rows"], rel
    report = (out / "report.html").read_text(encoding="utf-8")
    assert "<html" in report and name in report


@pytest.mark.parametrize("quiet", [False, True], ids=["progress", "quiet"])
@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_campaign_runs_end_to_end(name, quiet, tmp_path):
    out = tmp_path / name
    # The bar drawn as on a terminal (rich reads TTY_COMPATIBLE), as a user at a prompt sees it.
    env = os.environ | {"TTY_COMPATIBLE": "1", "COLUMNS": "120"}
    run = _wc("run", name, "--out", str(out), *(["--quiet"] if quiet else []), env=env)
    assert run.returncode == 0, f"exit {run.returncode}\n{run.stderr[-4000:]}"
    assert f"-> {out}" in run.stdout + run.stderr
    bar = " ETA " in run.stderr
    assert bar is not quiet, run.stderr[-2000:]
    _check_outputs(out, name)
