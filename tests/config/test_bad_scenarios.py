"""Every class of bad scenario: exit code 2, one clear message, no traceback, nothing written."""

import pytest

GOOD_HEAD = "extends: default\nname: t\n"

CASES = {
    # id: (file content (str or bytes), expected fragments in stderr)
    "unknown_top_key": (GOOD_HEAD + "ulmm:\n  alpha: 5\n", ["ulmm", "unknown key", ":3"]),
    "unknown_nested_key": (GOOD_HEAD + "ulm:\n  filter:\n    tauu: 0.1\n", ["ulm.filter.tauu", "unknown key", ":5"]),
    "wrong_type": (GOOD_HEAD + "ulm:\n  alpha: fast\n", ["ulm.alpha", "expected a number", "'fast'", ":4"]),
    "bool_as_number": (GOOD_HEAD + "seed: true\n", ["seed", "expected a number, got the boolean true", ":3"]),
    "quoted_number": (GOOD_HEAD + "seed: '5'\n", ["seed", "got the string '5' (write it without quotes)", ":3"]),
    "number_as_bool": (GOOD_HEAD + "compare:\n  tuned_baselines: 1\n", ["compare.tuned_baselines",
                                                                         "expected true or false, got 1", ":4"]),
    "string_in_a_number_list": (GOOD_HEAD + "tune_alpha:\n  grid: [3, '5']\n", ["tune_alpha.grid",
                                                                               "got the string '5'"]),
    "alpha_zero": (GOOD_HEAD + "ulm:\n  alpha: 0\n", ["ulm.alpha", "greater than 0", ":4"]),
    "alpha_negative": (GOOD_HEAD + "ulm:\n  alpha: -5\n", ["ulm.alpha", "greater than 0"]),
    "filter_tau_zero": (GOOD_HEAD + "ulm:\n  filter:\n    tau: 0\n", ["ulm.filter.tau", "greater than 0", ":5"]),
    "input_filter_negative": (GOOD_HEAD + "design:\n  input_filter_tau: -0.1\n",
                              ["design.input_filter_tau", "greater than 0"]),
    "vmin_ge_vmax": (
        GOOD_HEAD + "simulation:\n  random:\n    v_min: 30\n    v_max: 10\n",
        ["simulation.random", "v_min must be below v_max", "v_min=30"],
    ),
    "nan_value": (GOOD_HEAD + "ulm:\n  alpha: .nan\n", ["ulm.alpha", "finite"]),
    "inf_value": (GOOD_HEAD + "ulm:\n  alpha: .inf\n", ["ulm.alpha"]),
    "huge_value": (GOOD_HEAD + "ulm:\n  alpha: 1.0e300\n", ["ulm.alpha", "less than or equal"]),
    "empty_file": ("", ["empty"]),
    "comment_only": ("# nothing here\n", ["empty"]),
    "not_yaml": ("ulm: [alpha: 5\n  filter: {\n", ["not valid YAML"]),
    "top_level_list": ("- a\n- b\n", ["expected a mapping", "list"]),
    "section_not_mapping": (GOOD_HEAD + "ulm: 5\n", ["ulm", "valid dictionary"]),
    "non_utf8": (b"name: t\nulm:\n  alpha: \xff\xfe\n", ["not valid UTF-8", ":3"]),
    "bad_extends": ("extends: nosuchbase\n", ["extends", "nosuchbase", "not found"]),
    "empty_list": (GOOD_HEAD + "simulation:\n  controllers: []\n", ["simulation.controllers", "at least 1"]),
    "bad_enum": (GOOD_HEAD + "ulm:\n  form: sideways\n", ["ulm.form", "'feedforward'", "'sideways'"]),
    "alpha_auto_with_gain_ratio": (GOOD_HEAD + "ulm:\n  alpha_auto: true\n  alpha_gain_ratio: 2\n",
                                   ["alpha_auto chooses a fixed alpha", "alpha_gain_ratio"]),
    "cap_unmet_unknown": (GOOD_HEAD + "tune_baseline:\n  cap_unmet: relax\n", ["tune_baseline.cap_unmet", "'error'"]),
    "resolution_one": (GOOD_HEAD + "tune_baseline:\n  resolution: 1\n",
                       ["tune_baseline.resolution", "greater than 1"]),
    "bad_rates": (GOOD_HEAD + "simulation:\n  controller_dt: 0.0015\n", ["simulation", "whole multiple"]),
    "python_tag": (GOOD_HEAD + "ulm: !!python/object:os.system {}\n", ["not valid YAML"]),
    "estimated_needs_paper_filter": (GOOD_HEAD + "ulm:\n  acceleration: estimated\n",
                                     ["ulm", "estimated needs filter.kind: paper"]),
    "alpha_scheduled_and_following_gain": (GOOD_HEAD + "ulm:\n  schedule_alpha: true\n  alpha_gain_ratio: 2\n",
                                           ["ulm", "exclude each other"]),
    "shift_release_without_hold": (GOOD_HEAD + "ulm:\n  shift_release_s: 0.5\n", ["ulm", "needs shift_hold_s"]),
    "grid_basis_without_rate": (GOOD_HEAD + "synthesis:\n  method: grid\n  grid:\n    basis: [P_d, b]\n",
                                ["synthesis.grid", "'b'", "needs a finite rate bound", ":5"]),
    "actuation_hysteresis_inverted": (
        GOOD_HEAD + "simulation:\n  actuation:\n    brake_on_pct: 1\n    brake_off_pct: 3\n",
        ["simulation.actuation", "release threshold"],
    ),
}


def _assert_clean_failure(res, results, fragments, name):
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout
    assert res.stderr.startswith("error:"), res.stderr
    for frag in fragments:
        assert frag in res.stderr, f"{frag!r} not in {res.stderr!r}"
    assert name in res.stderr
    assert not results.exists(), "a bad scenario must not write anything"


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario(cli, tmp_path, case):
    content, fragments = CASES[case]
    f = tmp_path / f"{case}.yaml"
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    results = tmp_path / "results"
    res = cli("synth", f, "--results-dir", results)
    _assert_clean_failure(res, results, fragments, f.name)


def test_missing_file(cli, tmp_path):
    results = tmp_path / "results"
    res = cli("simulate", tmp_path / "nope.yaml", "--results-dir", results)
    _assert_clean_failure(res, results, ["no such file"], "nope.yaml")


def test_directory_instead_of_file(cli, tmp_path):
    d = tmp_path / "adir.yaml"
    d.mkdir()
    results = tmp_path / "results"
    res = cli("compare", d, "--results-dir", results)
    _assert_clean_failure(res, results, ["is a directory"], "adir.yaml")


def test_json_format_reports_error_object(cli, tmp_path):
    import json

    f = tmp_path / "s.yaml"
    f.write_text(GOOD_HEAD + "ulm:\n  alpha: 0\n")
    res = cli("synth", f, "--format", "json", "--results-dir", tmp_path / "r")
    assert res.returncode == 2
    out = json.loads(res.stdout)
    assert out["status"] == "error" and out["exit_code"] == 2 and "ulm.alpha" in out["error"]


def test_every_shipped_scenario_is_valid():
    from pathlib import Path

    from ulmlpv.config import load_scenario

    root = Path(__file__).resolve().parents[2]
    files = sorted((root / "scenarios").glob("*.yaml"))
    assert files
    for f in files:
        load_scenario(f)


@pytest.mark.parametrize(
    "content, fragment",
    [
        (GOOD_HEAD + "design:\n  input_filter_tau: 0.015\n", "below two controller samples"),
        (GOOD_HEAD + "ulm:\n  filter:\n    tau: 0.005\n", "below the controller sample time"),
        (GOOD_HEAD + "ulm:\n  alpha: 30\n  schedule_alpha: true\n  alpha_range: [2, 20]\n", "outside ulm.alpha_range"),
    ],
)
def test_cross_section_checks_write_nothing(cli, tmp_path, content, fragment):
    f = tmp_path / "x.yaml"
    f.write_text(content)
    results = tmp_path / "results"
    res = cli("simulate", f, "--results-dir", results)
    _assert_clean_failure(res, results, [fragment], f.name)


def test_an_override_does_not_hide_a_malformed_section(tmp_path):
    from ulmlpv.config import load_scenario
    from ulmlpv.errors import ConfigError

    f = tmp_path / "s.yaml"
    f.write_text(GOOD_HEAD + "simulation: abc\n")
    with pytest.raises(ConfigError) as err:
        load_scenario(f, ["simulation.controllers=[ip]"])
    assert "'simulation' in the scenario is str 'abc', not a section" in err.value.render()
    g = tmp_path / "empty.yaml"  # an empty section is a section
    g.write_text(GOOD_HEAD + "simulation:\n")
    assert load_scenario(g, ["simulation.controllers=[ip]"]).scenario.simulation.controllers == ["ip"]
