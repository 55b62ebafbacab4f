"""Work is bounded and outputs are checked before any of it: a profile file's span has a limit,
a FIFO is refused by type instead of blocking, and ``identify -o`` never overwrites an input or
fails after the work."""

import json
import os
import shutil

import pytest
from conftest import ROOT, run_cli

from ulmlpv.errors import ConfigError
from ulmlpv.simulation.profiles import drive_cycle

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"


def _nothing_written(res_dir):
    return not (res_dir / "runs").exists() and not (res_dir / "cache").exists()


def test_a_profile_longer_than_the_limit_is_refused_up_front(tmp_path):
    long = tmp_path / "long.csv"
    long.write_text("t_s,v_kmh\n0,30\n10000000,30\n")
    res = run_cli("simulate", SCEN, "--profile", long, "--results-dir", tmp_path / "res", "--format", "json",
                  timeout=60)
    assert res.returncode == 2, res.stderr
    err = json.loads(res.stdout)["error"]
    assert "1e+07 s" in err and "10000 s limit" in err and "simulation.max_profile_s" in res.stderr
    assert _nothing_written(tmp_path / "res")


def test_the_span_limit_is_an_explicit_option(tmp_path):
    f = tmp_path / "slow.csv"
    f.write_text("t_s,v_kmh\n0,0\n15000,40\n")
    with pytest.raises(ConfigError, match="10000 s limit"):
        drive_cycle(f)
    assert drive_cycle(f, max_span_s=2.0e4).t[-1] == pytest.approx(15000.0)
    over = run_cli("config", "show", SCEN, "--set", "simulation.max_profile_s=1e6")
    assert over.returncode == 2 and "max_profile_s" in over.stderr


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_by_type_not_read(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    res = run_cli("simulate", SCEN, "--profile", fifo, "--results-dir", tmp_path / "res", "--format", "json",
                  timeout=30)
    assert res.returncode == 2 and "named pipe (FIFO)" in json.loads(res.stdout)["error"]
    scen = tmp_path / "pipe.yaml"
    os.mkfifo(scen)
    res = run_cli("simulate", scen, "--results-dir", tmp_path / "res", "--format", "json", timeout=30)
    assert res.returncode == 2 and "named pipe (FIFO)" in json.loads(res.stdout)["error"]
    assert _nothing_written(tmp_path / "res")


def test_identify_output_is_checked_before_any_work(tmp_path):
    scen = tmp_path / "s.yaml"
    shutil.copy(SCEN, scen)
    before = scen.read_bytes()
    cases = [(scen, "is an input of this run (its scenario file)"),
             (tmp_path / "nope" / "x.json", "does not exist")]
    for target, says in cases:
        res = run_cli("identify", scen, "-o", target, "--results-dir", tmp_path / "res", "--format", "json",
                      timeout=60)
        assert res.returncode == 2, res.stderr
        err = json.loads(res.stdout)["error"]
        assert err.startswith(f"-o {target}") and says in err
    assert scen.read_bytes() == before and _nothing_written(tmp_path / "res")


@pytest.mark.parametrize("args, says", [
    (["--scheduler", "tcp://127.0.0.1:1"], "only the Dask backend"),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach it"),
    (["--backend", "dask", "--scheduler", "tcp://[::1"], "not an address"),
    (["--backend", "dask", "--scheduler", "127.0.0.1:8786"], "not a scheduler address"),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:99999"], "not an address"),
])
def test_a_scheduler_is_checked_before_any_work(tmp_path, args, says):
    res = run_cli("compare", SCEN, *args, "--results-dir", tmp_path / "res", "--format", "json", timeout=60)
    assert res.returncode == 2, res.stderr
    err = json.loads(res.stdout)["error"]
    assert err.startswith("--scheduler ") and says in err, err
    assert _nothing_written(tmp_path / "res")


def test_an_endpoint_that_is_not_dask_is_a_usage_error(tmp_path):
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    port = srv.getsockname()[1]

    def junk():  # answers every connection with bytes that are not Dask's protocol
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            conn.sendall(b"\xff" * 64)
            conn.close()

    threading.Thread(target=junk, daemon=True).start()
    try:
        from ulmlpv.errors import UsageError
        from ulmlpv.experiments.parallel import run_tasks

        pytest.importorskip("dask.distributed")
        with pytest.raises(UsageError, match="no Dask scheduler answered"):
            run_tasks(abs, [1, -2], backend="dask", scheduler=f"tcp://127.0.0.1:{port}", quiet=True)
    finally:
        srv.close()
