"""scripts/sweep.py --address on a real two-node Ray cluster started for these tests: `ray start --head` and
`ray start --address` on this machine (``--node-ip-address 127.0.0.1``), one CPU each, so the sweep's two
one-CPU trials run side by side, one on each node. Each trial's Tune result (``tune/<trial>/result.json``) names
the node it ran on."""

import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "sweep.py"
RAY = Path(sys.executable).with_name("ray")
#: Two configurations, one seed: two trials of one 32-step rollout, 2 validation tasks, no held-out evaluation.
#: No --max-concurrent: as many trials at once as the cluster's CPUs allow, one per node.
TINY = [
    "--grid", '{"n_steps": [32], "batch_size": [32], "n_epochs": [1], "learning_rate": [0.0001, 0.0003]}',
    "--seeds", "0", "--timesteps", "32", "--eval-every", "0", "--eval-episodes", "2", "--checkpoint-every", "0",
    "--test-episodes", "0", "--cpus-per-trial", "1",
]  # fmt: skip
#: The alive nodes as JSON (node id -> CPUs), once there are as many as argv[2] asks for (30 s at most).
NODES = """
import json, sys, time
import ray
ray.init(address=sys.argv[1], include_dashboard=False, log_to_driver=False)
for _ in range(300):
    nodes = {n["NodeID"]: n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]}
    if len(nodes) == int(sys.argv[2]):
        break
    time.sleep(0.1)
print(json.dumps(nodes))
"""
START_S = 60.0
STOP_S = 20.0


@dataclass
class Cluster:
    address: str
    env: dict[str, str]
    nodes: dict[str, float]  # node id -> CPUs


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def cluster_environment() -> dict[str, str]:
    """This checkout on the path, and a token of the cluster's own: Ray 2.60 turns token authentication on for
    `ray start --head` whenever ~/.ray/auth_token exists, and then every node and driver must present it."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    env.pop("RAY_ADDRESS", None)
    return env | {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}


def start_node(arguments: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """`ray start --block ...` in a process group of its own (so that exactly its processes can be stopped), once
    it says the node is up; fails with its output if it does not."""
    with log.open("wb") as sink:
        process = subprocess.Popen(
            [str(RAY), "start", "--block", "--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--num-gpus", "0",
             "--disable-usage-stats", *arguments],
            stdout=sink, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )  # fmt: skip
    deadline = time.monotonic() + START_S
    while b"Ray runtime started" not in log.read_bytes():
        if process.poll() is not None or time.monotonic() > deadline:
            stop_node(process)
            pytest.fail(f"`ray start {' '.join(arguments)}` did not start a node:\n{log.read_text()[-4000:]}")
        time.sleep(0.2)
    return process


def stop_node(process: subprocess.Popen[bytes]) -> None:
    """SIGTERM to `ray start --block` (it drains the node and ends its processes), then SIGKILL to whatever of its
    process group is left."""
    if process.poll() is None:
        process.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(STOP_S)
    with contextlib.suppress(ProcessLookupError):  # the group is gone already
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A head and a second node, one CPU each, on a private temporary folder (no other Ray on this machine finds
    them: `ray.init()` elsewhere still starts its own); stopped, and the folder removed, even on failure."""
    logs = tmp_path_factory.mktemp("ray_nodes")
    temp_dir = tempfile.mkdtemp(prefix="bfr-ray-")  # short: Ray's socket paths inside it must fit 107 bytes
    env = cluster_environment()
    address = f"127.0.0.1:{free_port()}"
    nodes: list[subprocess.Popen[bytes]] = []
    try:
        nodes.append(
            start_node(
                ["--head", "--port", address.split(":")[1], "--include-dashboard", "false", "--temp-dir", temp_dir],
                logs / "head.log",
                env,
            )
        )
        nodes.append(start_node(["--address", address], logs / "node.log", env))
        found = subprocess.run(
            [sys.executable, "-c", NODES, address, "2"], env=env, capture_output=True, text=True, timeout=120
        )
        assert found.returncode == 0, found.stdout + found.stderr
        yield Cluster(address, env, json.loads(found.stdout.strip().splitlines()[-1]))
    finally:
        for process in reversed(nodes):
            stop_node(process)
        shutil.rmtree(temp_dir, ignore_errors=True)


@pytest.fixture(scope="module")
def sweep(cluster, tmp_path_factory):
    """scripts/sweep.py --address on the cluster: (its output, exit status, out)."""
    out = tmp_path_factory.mktemp("sweep_cluster") / "sweep"
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(out), "--address", cluster.address, *TINY],
        cwd=REPO, env=cluster.env, capture_output=True, text=True, timeout=400,
    )  # fmt: skip
    return completed.stdout + completed.stderr, completed.returncode, out


def test_the_cluster_has_two_nodes_of_one_cpu(cluster):
    assert sorted(cluster.nodes.values()) == [1.0, 1.0], cluster.nodes


def test_the_sweep_on_the_cluster_finishes_and_chooses_a_configuration(sweep):
    output, status, out = sweep
    assert status == 0, output[-6000:]
    assert "[sweep] 2/2 trials done" in output
    summary = json.loads((out / "summary.json").read_text())
    assert [c["complete"] for c in summary["configurations"]] == [True, True]
    means = [c["validation_success_mean"] for c in summary["configurations"]]
    assert summary["best_config"] in (0, 1) and means[summary["best_config"]] == max(means)
    assert f"**Best configuration: {summary['best_config']}**" in (out / "sweep.md").read_text()
    for config in (0, 1):
        run = out / "runs" / f"config{config}_seed0"
        assert {"model.zip", "best_model.zip", "train.rrd", "summary.json"} <= {p.name for p in run.iterdir()}


def test_the_trials_ran_on_both_nodes(cluster, sweep):
    output, status, out = sweep
    assert status == 0, output[-6000:]
    results = [
        json.loads((out / "tune" / f"config{config}_seed0" / "result.json").read_text().splitlines()[-1])
        for config in (0, 1)
    ]
    assert [r["trial"] for r in results] == ["config0_seed0", "config1_seed0"] and all(r["done"] for r in results)
    assert {r["node_id"] for r in results} == set(cluster.nodes)  # one trial on each node
    assert len({r["node_ip"] for r in results}) == 1  # one machine: Tune's node_ip does not tell them apart


def test_every_trials_progress_reaches_the_driver(sweep):
    """Ray would fold the two trials' similar lines into one ("[repeated 2x across cluster]")."""
    output, _, _ = sweep
    assert "repeated" not in output
    for config in (0, 1):
        assert f"[config{config}_seed0] training PPO" in output and f"[config{config}_seed0] done: 32 steps" in output
