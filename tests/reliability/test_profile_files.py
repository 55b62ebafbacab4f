"""Profile CSVs: encoding, BOM, size limits, plausible speeds, spans, with file and line."""

import pytest
from conftest import ROOT, run_cli

from ulmlpv.errors import ConfigError
from ulmlpv.simulation import profiles
from ulmlpv.simulation.profiles import drive_cycle, load_cycle_csv

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"


def test_non_utf8_names_file_and_line(tmp_path):
    f = tmp_path / "latin.csv"
    f.write_bytes(b"t_s,v_kmh\n0,10\n1,1\xe9\n")
    with pytest.raises(ConfigError, match=r"latin.csv:3: not valid UTF-8"):
        load_cycle_csv(f)


def test_utf8_bom_is_stripped(tmp_path):
    f = tmp_path / "bom.csv"
    f.write_bytes(b"\xef\xbb\xbft_s,v_kmh\n0,10\n1,12\n2,14\n")
    t, v = load_cycle_csv(f)
    assert list(t) == [0, 1, 2]


def test_implausible_speed_names_line(tmp_path):
    f = tmp_path / "fast.csv"
    f.write_text("t_s,v_kmh\n0,10\n1,400\n")
    with pytest.raises(ConfigError, match=r"fast.csv:3: speed 400 km/h"):
        load_cycle_csv(f)


def test_span_shorter_than_the_controller_step(tmp_path):
    f = tmp_path / "short.csv"
    f.write_text("t_s,v_kmh\n0,10\n0.005,10\n")
    with pytest.raises(ConfigError, match=r"short.csv: the samples span 0.005 s"):
        drive_cycle(str(f), dt=0.01)


def test_row_and_byte_limits(tmp_path, monkeypatch):
    f = tmp_path / "long.csv"
    f.write_text("t_s,v_kmh\n" + "".join(f"{i},10\n" for i in range(50)))
    monkeypatch.setattr(profiles, "MAX_CSV_ROWS", 20)
    with pytest.raises(ConfigError, match="more than 20 rows"):
        load_cycle_csv(f)
    monkeypatch.setattr(profiles, "MAX_CSV_BYTES", 100)
    with pytest.raises(ConfigError, match="larger than"):
        load_cycle_csv(f)


@pytest.mark.parametrize("content", [b"t_s,v_kmh\n0,10\n1,1\xff\n", b"t_s,v_kmh\n0,10\n1,999\n",
                                     b"t_s,v_kmh\n0,10\n0.001,10\n"])
def test_cli_refuses_before_any_stage(tmp_path, content):
    f = tmp_path / "p.csv"
    f.write_bytes(content)
    res = run_cli("simulate", SCEN, "--profile", f, "--results-dir", tmp_path / "r")
    assert res.returncode == 2, res.stderr
    assert "p.csv" in res.stderr and "Traceback" not in res.stderr and "internal error" not in res.stderr
    assert not (tmp_path / "r").exists()
