"""``extends:`` stays inside the allowed folders and never echoes a foreign file."""

import pytest
from conftest import run_cli

from ulmlpv.config.loader import load_scenario
from ulmlpv.errors import ConfigError


@pytest.mark.parametrize("target", ["/etc/passwd", "../../../../../../etc/passwd", "../outside"])
def test_extends_outside_is_refused_without_echo(tmp_path, target):
    (tmp_path / "outside.yaml").write_text("name: secret-outside\n")
    sc_dir = tmp_path / "scen"
    sc_dir.mkdir()
    sc = sc_dir / "s.yaml"
    sc.write_text(f"extends: {target}\nname: x\n")
    res = run_cli("config", "show", sc)
    assert res.returncode == 2, res.stderr
    assert "root:" not in res.stderr and "secret-outside" not in res.stdout + res.stderr
    assert "outside the folders" in res.stderr or "not found" in res.stderr


def test_extends_inside_and_allow_list(tmp_path, monkeypatch):
    sc_dir = tmp_path / "scen"
    (sc_dir / "base").mkdir(parents=True)
    (sc_dir / "base" / "b.yaml").write_text("extends: default\nname: from-base\n")
    sc = sc_dir / "s.yaml"
    sc.write_text("extends: base/b\nseed: 5\n")
    assert load_scenario(sc).scenario.name == "from-base"
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "team.yaml").write_text("extends: default\nname: team\n")
    sc.write_text(f"extends: {shared / 'team'}\n")
    with pytest.raises(ConfigError, match="outside the folders"):
        load_scenario(sc)
    monkeypatch.setenv("ULMLPV_EXTENDS_PATH", str(shared))
    assert load_scenario(sc).scenario.name == "team"


def test_non_yaml_target_in_an_allowed_folder_is_not_echoed(tmp_path):
    (tmp_path / "notes.yaml").write_text("password hunter2 is here\n")
    sc = tmp_path / "s.yaml"
    sc.write_text("extends: notes\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(sc)
    assert "hunter2" not in str(exc.value.render()) and "not a scenario file" in exc.value.render()
