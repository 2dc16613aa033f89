"""Studies on a real Dask cluster that fails: a ``dask scheduler`` and a ``dask worker`` started
here (subprocesses on 127.0.0.1, fixed free ports) and killed while ``softtripod sweep`` runs, a
port that is not Dask, a cluster without workers, and malformed addresses; every command as a
user runs it (a subprocess), every wait bounded."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from softtripod.experiments.study import ResultStore, load_study, plan_runs

from .test_sweep import write_study

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}


def _port_free(port):
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _free_ports(n, start=28731):
    """n TCP ports free on 127.0.0.1 now, from a fixed range (the same ones from run to run)."""
    ports = [p for p in range(start, start + 400) if _port_free(p)][:n]
    assert len(ports) == n
    return ports


def _wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def _accepts(port):
    with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=1):
        return True
    return False


class Cluster:
    """A scheduler and (optionally) one worker process, both killable."""

    def __init__(self, tmp_path, port, dashboard):
        self.tmp_path, self.port, self.dashboard = tmp_path, port, dashboard
        self.address = f"tcp://127.0.0.1:{port}"
        self.procs = []

    def _start(self, *args):
        log = open(self.tmp_path / f"dask-{len(self.procs)}.log", "w")
        proc = subprocess.Popen([str(BIN / "dask"), *args], stdout=log, stderr=subprocess.STDOUT,
                                cwd=self.tmp_path, start_new_session=True)
        log.close()
        self.procs.append(proc)
        return proc

    def start_scheduler(self):
        self.scheduler = self._start("scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                     "--dashboard-address", f"127.0.0.1:{self.dashboard}")
        _wait_for(lambda: _accepts(self.port), 60, "the scheduler")

    def start_worker(self):
        from distributed import Client

        self.worker = self._start("worker", self.address, "--nthreads", "1", "--no-nanny",
                                  "--no-dashboard", "--host", "127.0.0.1")
        with Client(self.address, timeout="20s") as client:
            client.wait_for_workers(1, timeout=60)

    def kill(self, proc):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def close(self):
        for proc in self.procs:
            if proc.poll() is None:
                self.kill(proc)


@pytest.fixture
def cluster(tmp_path):
    port, dashboard = _free_ports(2)
    c = Cluster(tmp_path, port, dashboard)
    try:
        yield c
    finally:
        c.close()


def _sweep(study, out, *extra, env=None):
    return [sys.executable, "-m", "softtripod.cli.main", "sweep", str(study), "--out", str(out),
            "--no-progress", *extra]


def _parts(out):
    return list((out / "parts").glob("part-*.parquet")) if (out / "parts").exists() else []


def _one_line_error(stderr, *words):
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in lines if ln.startswith("softtripod sweep: error:")]
    assert len(errors) == 1, stderr
    for word in words:
        assert word in errors[0], errors[0]
    return errors[0]


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_scheduler_then_worker_killed_mid_sweep_runs_are_not_run_and_resume(tmp_path, plan_writer,
                                                                            cluster):
    # runs long enough (about 0.1 s each) that a kill lands while some are still to come
    study = write_study(tmp_path, plan_writer, duration=6.0, seeds=(1, 2, 3))
    out = tmp_path / "out"
    total = 8 * 3 * 2
    planned = {r.run_id for r in plan_runs(load_study(study), {"paper": "paper"})}
    cluster.start_scheduler()
    cluster.start_worker()
    env = {**ENV, "SOFTTRIPOD_NO_WORKER_TIMEOUT_S": "6"}

    # 1. the scheduler dies half way: the runs in flight and not started are "not run"
    proc = subprocess.Popen(_sweep(study, out, "--scheduler", cluster.address), env=env,
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    _wait_for(lambda: len(_parts(out)) >= 4 or proc.poll() is not None, 180, "four runs")
    assert proc.poll() is None, "the sweep finished before the scheduler could be killed"
    cluster.kill(cluster.scheduler)
    tic = time.monotonic()
    stdout, stderr = proc.communicate(timeout=60)
    assert time.monotonic() - tic < 30
    assert proc.returncode == 1, stderr
    line = _one_line_error(stderr, "not run", cluster.address, "run the same command again")
    stored = ResultStore(out).to_pandas()
    assert 4 <= len(stored) < total
    assert stored["error"].isna().all(), "an engine fault was stored as a run's failure"
    assert f"{total - len(stored)} of {total} runs not run" in line
    cluster.kill(cluster.worker)

    # 2. a new cluster on the same address, whose only worker is killed half way
    cluster.start_scheduler()
    cluster.start_worker()
    before = len(stored)
    proc = subprocess.Popen(_sweep(study, out, "--scheduler", cluster.address), env=env,
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    _wait_for(lambda: len(ResultStore(out).to_pandas()) >= before + 3 or proc.poll() is not None,
              180, "three more runs")
    assert proc.poll() is None, "the sweep finished before the worker could be killed"
    cluster.kill(cluster.worker)
    stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 1, stderr
    _one_line_error(stderr, "not run", cluster.address, "has no workers")
    stored = ResultStore(out).to_pandas()
    assert before + 3 <= len(stored) < total and stored["error"].isna().all()

    # 3. a worker again: the resume runs exactly the runs without a result, exit 0
    cluster.start_worker()
    done = subprocess.run(_sweep(study, out, "--scheduler", cluster.address), env=env,
                          cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    assert f"{total} runs ({total - len(stored)} now, {len(stored)} from before, 0 failed)" \
        in done.stdout
    table = pd.read_parquet(out / "results.parquet")
    assert set(table["run_id"]) == planned and table["run_id"].is_unique
    assert "Traceback" not in done.stderr


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_port_that_is_not_dask_and_a_cluster_without_workers_fail_in_bounded_time(
        tmp_path, plan_writer, cluster):
    study = write_study(tmp_path, plan_writer)
    http_port, = _free_ports(1, start=28931)
    server = subprocess.Popen([sys.executable, "-m", "http.server", str(http_port), "--bind",
                               "127.0.0.1"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for(lambda: _accepts(http_port), 30, "the HTTP server")
        tic = time.monotonic()
        done = subprocess.run(_sweep(study, tmp_path / "a", "--scheduler",
                                     f"tcp://127.0.0.1:{http_port}"),
                              env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=60)
        assert time.monotonic() - tic < 40
        assert done.returncode == 1
        _one_line_error(done.stderr, f"tcp://127.0.0.1:{http_port}",
                        "does not answer as a Dask scheduler")
    finally:
        server.kill()
        server.wait(timeout=10)
    assert not _parts(tmp_path / "a")

    cluster.start_scheduler()
    tic = time.monotonic()
    done = subprocess.run(_sweep(study, tmp_path / "b", "--scheduler", cluster.address),
                          env={**ENV, "SOFTTRIPOD_NO_WORKER_TIMEOUT_S": "3"}, cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert time.monotonic() - tic < 40
    assert done.returncode == 1
    _one_line_error(done.stderr, cluster.address, "has no workers (waited 3 s)")
    # nothing reached: a refused port, one line too
    port, = _free_ports(1, start=29131)
    done = subprocess.run(_sweep(study, tmp_path / "c", "--scheduler", f"127.0.0.1:{port}"),
                          env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    _one_line_error(done.stderr, f"cannot reach the Dask scheduler at 127.0.0.1:{port}")


@pytest.mark.parametrize("address", ["not a url", "http://127.0.0.1:8787/status", "tcp://host"])
def test_a_malformed_scheduler_address_is_a_usage_error_of_every_engine_command(tmp_path, address):
    (tmp_path / "s.toml").write_text("")
    for command in (["sweep", "studies/robustness.toml", "--out", str(tmp_path / "o")],
                    ["tune", "paper/step_y.toml", "--out", str(tmp_path / "t.toml")],
                    ["reproduce", "--quick", "--out", str(tmp_path / "r")]):
        tic = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "softtripod.cli.main", *command,
                               "--scheduler", address], env=ENV, cwd=tmp_path,
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (command, done.stderr)
        assert "Traceback" not in done.stderr
        error = [ln for ln in done.stderr.splitlines() if "error:" in ln]
        assert len(error) == 1 and "argument --scheduler" in error[0]
        assert "tcp://host:8786" in error[0] and repr(address) in error[0]
        assert time.monotonic() - tic < 20     # before any local work
        assert not (tmp_path / "o").exists() and not (tmp_path / "r").exists()


def test_reproduce_checks_its_scheduler_before_any_local_work(tmp_path):
    port, = _free_ports(1, start=29331)
    tic = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "softtripod.cli.main", "reproduce", "--quick",
                           "--out", str(tmp_path / "r"), "--scheduler", f"tcp://127.0.0.1:{port}"],
                          env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        f"softtripod reproduce: error: cannot reach the Dask scheduler at tcp://127.0.0.1:{port}: "
        f"Connection refused"]
    assert time.monotonic() - tic < 15 and not (tmp_path / "r").exists()
