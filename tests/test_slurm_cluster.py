"""The workflow on a real (one-node, localhost) SLURM cluster: ci/slurm-cluster-test, run as a test.

Deselected by default (pyproject.toml's addopts): `pytest -m slurm` runs it. It needs root and apt (it installs
slurm-wlm and munge when missing and starts munged, slurmctld and slurmd); it takes several minutes.
"""

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "ci" / "slurm-cluster-test"
TIMEOUT_S = 45 * 60


@pytest.mark.slurm
def test_the_workflow_on_a_one_node_slurm_cluster_matches_a_local_run(request, tmp_path):
    if "slurm" not in (request.config.option.markexpr or "").replace("not slurm", ""):
        pytest.skip("the SLURM cluster test runs only when selected: pytest -m slurm")
    if os.geteuid() != 0:
        pytest.skip("needs root: it installs slurm-wlm and munge and starts slurmctld and slurmd")
    if shutil.which("apt-get") is None or shutil.which("dpkg") is None:
        pytest.skip("needs apt-get and dpkg (Debian or Ubuntu) to install slurm-wlm and munge")
    out = tmp_path / "slurm-cluster-test.log"
    with out.open("w") as log:
        # Its scratch directory is its default under /tmp (pytest's tmp_path is too long for the munge socket).
        proc = subprocess.Popen([str(SCRIPT)], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        try:
            rc = proc.wait(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            # SIGTERM lets the script cancel its jobs and stop its daemons; SIGKILL only if it does not.
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            rc = None
    text = out.read_text()
    print(text)
    assert rc is not None, f"{SCRIPT.name} did not finish in {TIMEOUT_S // 60} min:\n{text[-5000:]}"
    assert rc == 0, f"{SCRIPT.name} failed (exit {rc}):\n{text[-5000:]}"
    assert "SLURM jobs: all" in text and "results: the same" in text and "PASSED" in text, text[-5000:]
