"""Every shipped campaign runs end to end, typed as a user types it: ``./scripts/wc run NAME --out DIR``.

Each entry of ``wc-campaign list`` runs its real spec (no reduced size) through the real
command line in a fresh process, with the progress bar (drawn as on a terminal): exit code 0,
every output the manifest lists present with its checksum and row count, and ``report.html``
beside them. This tier is what catches ``run tune`` ending with ``done=466.0: must be in
[0, total=465.0]`` after minutes of work (issue 18).

Then the same command with ``--quiet``. By default it reruns into the first run's folder with
``--resume`` (a user's rerun after an interrupt): every chunk is verified and reused, the
tables and the report are written again, so the quiet path of the command line, the resume
and the outputs are checked without computing every campaign twice (the quiet run computes
with the same code minus the bar). ``WC_SHIPPED_QUIET=fresh`` runs the quiet variant from
scratch into its own folder instead (doubles the tier's time).

The ANDES examples (``examples/kundur_two_area.toml``, ``examples/ieee39.toml``) are skipped,
with the reason, where ANDES is not importable; ``tests/test_channels.py`` checks that they
exit 2 there with the install hint.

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

from andes_examples import ANDES_EXAMPLES, ANDES_MISSING, ANDES_SKIP_REASON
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


def _run(name: str, out: Path, *extra: str) -> subprocess.CompletedProcess:
    # The bar drawn as on a terminal (rich reads TTY_COMPATIBLE), as a user at a prompt sees it.
    env = os.environ | {"TTY_COMPATIBLE": "1", "COLUMNS": "120"}
    run = _wc("run", name, "--out", str(out), *extra, env=env)
    assert run.returncode == 0, f"{name} {extra}: exit {run.returncode}\n{run.stderr[-4000:]}"
    assert f"-> {out}" in run.stdout + run.stderr
    assert (" ETA " in run.stderr) is ("--quiet" not in extra), run.stderr[-2000:]
    return run


@pytest.fixture(scope="module", params=[pytest.param(name, marks=pytest.mark.xdist_group(f"shipped-{name}"))
                                        for name in SHIPPED])
def with_progress(request, tmp_path_factory):
    """A shipped campaign's run with the progress bar: (name, folder, the finished command).

    One xdist group per campaign: its two tests share this run on one worker, and the
    campaigns spread over the workers (a file's tests are otherwise one group, tests/conftest.py).
    """
    name = request.param
    if name in ANDES_EXAMPLES and ANDES_MISSING:
        pytest.skip(f"{name}: {ANDES_SKIP_REASON}")
    out = tmp_path_factory.mktemp("shipped") / name
    return name, out, _run(name, out)


def test_a_shipped_campaign_runs_with_the_progress_bar(with_progress):
    name, out, _ = with_progress
    _check_outputs(out, name)


def test_a_shipped_campaign_runs_quiet(with_progress, tmp_path):
    name, out, _ = with_progress
    if os.environ.get("WC_SHIPPED_QUIET") == "fresh":
        out = tmp_path / name
        _run(name, out, "--quiet")
    else:
        run = _run(name, out, "--quiet", "--resume")
        assert "(0 chunks computed" in run.stdout, run.stdout
    _check_outputs(out, name)
