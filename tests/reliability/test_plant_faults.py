"""A user plant's faults are the user's: exit 2 at load/probe, exit 3 in a run."""

import json

import pytest
from conftest import run_cli
from userplant import GOOD, env, scenario, write_plant

RESET_OK = GOOD.split("    def step")[0]

FAULTS = {
    "step_raises": (RESET_OK + "    def step(self, u, dt):\n        raise ZeroDivisionError('oops')\n", "", "step("),
    "step_none": (RESET_OK + "    def step(self, u, dt):\n        return None\n", "", "None"),
    "step_string": (RESET_OK + "    def step(self, u, dt):\n        return 'fast'\n", "", "without the field"),
    "v_not_numeric": (RESET_OK + "    def step(self, u, dt):\n        return M('x', 0.0, 1, 100.0)\n", "", "'x'"),
    "v_nan": (RESET_OK + "    def step(self, u, dt):\n        return M(float('nan'), 0.0, 1, 100.0)\n", "", "v = nan"),
    "reset_raises": (GOOD.replace("self.v = float(v0)", "raise KeyError('v0')"), "", "reset("),
    "syntax_error": (GOOD, "def broken(:\n    pass\n", "syntax error"),
    "import_raises": (GOOD, "raise RuntimeError('no licence')\n", "RuntimeError: no licence"),
    "init_raises": ("    def __init__(self):\n        raise ValueError('no map')\n" + GOOD, "", "ValueError: no map"),
}


@pytest.mark.parametrize("case", list(FAULTS))
def test_fault_at_load_or_probe_is_exit_2_naming_the_plant(tmp_path, case):
    body, extra, expect = FAULTS[case]
    write_plant(tmp_path, body, extra)
    res = run_cli("simulate", scenario(tmp_path), "--results-dir", tmp_path / "res", "--format", "json",
                  env=env(tmp_path), timeout=60)
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "toyplant" in res.stderr and expect in res.stderr
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr
    assert not (tmp_path / "res").exists()
    assert json.loads(res.stdout)["exit_code"] == 2


def test_fault_during_simulation_is_exit_3_with_time_and_traceback_in_run_folder(tmp_path):
    body = GOOD.replace("        self.t += dt\n",
                        "        self.t += dt\n        if self.t > 2.5:\n            raise OverflowError('map edge')\n")
    write_plant(tmp_path, body)
    res = run_cli("simulate", scenario(tmp_path), "--results-dir", tmp_path / "res", "--format", "json",
                  env=env(tmp_path))
    assert res.returncode == 3, res.stderr
    err = res.stderr
    assert "plant toyplant:Toy: step(" in err and "OverflowError: map edge" in err and "t = 2.50" in err
    assert "Traceback" not in err and "too small ulm.alpha" not in err
    tb = next((tmp_path / "res" / "runs").glob("*/traceback.txt")).read_text()
    assert "OverflowError" in tb and "toyplant" in tb
    rec = json.loads(next((tmp_path / "res" / "runs").glob("*/run.json")).read_text())
    assert rec["status"] == "failed" and rec["exit_code"] == 3


@pytest.mark.parametrize("raise_", ["sys.exit(0)", "raise KeyboardInterrupt", "raise GeneratorExit"])
def test_an_exit_from_the_plant_is_a_fault_not_a_success(tmp_path, raise_):
    stop = f"        if self.t > 2.5:\n            import sys\n            {raise_}\n"
    body = GOOD.replace("        self.t += dt\n", "        self.t += dt\n" + stop)
    write_plant(tmp_path, body)
    res = run_cli("simulate", scenario(tmp_path), "--results-dir", tmp_path / "res", "--format", "json",
                  env=env(tmp_path))
    assert res.returncode == 3, (res.returncode, res.stderr)
    out = json.loads(res.stdout)
    assert out["status"] == "error" and "plant toyplant:Toy: step(" in out["error"]
    assert raise_.split("(")[0].split()[-1].replace("sys.exit", "SystemExit") in out["error"]
    rec = json.loads(next((tmp_path / "res" / "runs").glob("*/run.json")).read_text())
    assert rec["status"] == "failed" and rec["exit_code"] == 3


@pytest.mark.parametrize("where", ["import", "init"])
def test_an_exit_while_loading_the_plant_is_exit_2(tmp_path, where):
    if where == "import":
        write_plant(tmp_path, GOOD, "import sys\nsys.exit(0)\n")
    else:
        write_plant(tmp_path, "    def __init__(self):\n        import sys\n        sys.exit(0)\n" + GOOD)
    res = run_cli("simulate", scenario(tmp_path), "--results-dir", tmp_path / "res", "--format", "json",
                  env=env(tmp_path), timeout=60)
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "SystemExit" in json.loads(res.stdout)["error"] and not (tmp_path / "res").exists()


@pytest.mark.parametrize("hang, stops_by", [("while True:\n                pass", "raised in the call"),
                                            ("import time\n            time.sleep(600)", "the process ended")])
def test_a_plant_call_that_hangs_is_stopped_by_the_time_limit(tmp_path, hang, stops_by):
    stop = f"        if self.t > 2.5:\n            {hang}\n"
    write_plant(tmp_path, GOOD.replace("        self.t += dt\n", "        self.t += dt\n" + stop))
    scen = scenario(tmp_path)
    limit = "  plant: toyplant:Toy\n  plant_timeout_s: 1\n"
    scen.write_text(scen.read_text().replace("  plant: toyplant:Toy\n", limit))
    res = run_cli("simulate", scen, "--results-dir", tmp_path / "res", "--format", "json", env=env(tmp_path),
                  timeout=90)
    assert res.returncode == 3, (res.returncode, res.stderr[-1500:])
    out = json.loads(res.stdout)
    assert "plant toyplant:Toy: step(" in out["error"], stops_by
    assert "did not return within vehicle.plant_timeout_s = 1 s" in out["error"] and "t = 2.50" in out["error"]
    rec = json.loads(next((tmp_path / "res" / "runs").glob("*/run.json")).read_text())
    assert rec["status"] == "failed" and rec["exit_code"] == 3
