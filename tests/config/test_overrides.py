import pytest

from ulmlpv.config import load_scenario, parse_override
from ulmlpv.errors import ConfigError


@pytest.mark.parametrize(
    "text, key, value",
    [
        ("ulm.alpha=5", ("ulm", "alpha"), 5),
        ("ulm.alpha=5.5", ("ulm", "alpha"), 5.5),
        ("ulm.form=disturbance", ("ulm", "form"), "disturbance"),
        ("simulation.files=[a.csv, b.csv]", ("simulation", "files"), ["a.csv", "b.csv"]),
        ("ulm.schedule_alpha=true", ("ulm", "schedule_alpha"), True),
        ("name=a=b", ("name",), "a=b"),
        ("design.speed_range=[2, 30]", ("design", "speed_range"), [2, 30]),
    ],
)
def test_parse_override(text, key, value):
    assert parse_override(text) == (key, value)


@pytest.mark.parametrize("text", ["ulm.alpha", "=5", "ulm..alpha=1", "ulm.alpha=[1,"])
def test_parse_override_rejects(text):
    with pytest.raises(ConfigError) as e:
        parse_override(text)
    assert text in e.value.message


def test_override_applies_after_extends(paper_yaml):
    s = load_scenario(paper_yaml, ["ulm.alpha=3", "vehicle.road.grade_pct=2.5"]).scenario
    assert s.ulm.alpha == 3.0
    assert s.vehicle.road.grade_pct == 2.5
    # from configs/default.yaml through extends
    assert s.simulation.controller_dt == 0.01


def test_later_override_wins(paper_yaml):
    s = load_scenario(paper_yaml, ["ulm.alpha=3", "ulm.alpha=7"]).scenario
    assert s.ulm.alpha == 7.0


@pytest.mark.parametrize("text, path", [("ulm.alfa=1", "ulm.alfa"), ("ulm.filter.tauu=1", "ulm.filter.tauu"),
                                        ("nosuch=1", "nosuch"), ("ulm.alpha.x=1", "ulm.alpha.x")])
def test_unknown_override_key(paper_yaml, text, path):
    with pytest.raises(ConfigError) as e:
        load_scenario(paper_yaml, [text])
    assert path in e.value.render()


def test_invalid_override_value_names_the_override(paper_yaml):
    with pytest.raises(ConfigError) as e:
        load_scenario(paper_yaml, ["ulm.alpha=0"])
    msg = e.value.render()
    assert "--set ulm.alpha=0" in msg and "ulm.alpha" in msg and "greater than 0" in msg


def test_weight_shapes_are_checked_in_one_place():
    """WeightsConfig.check_shapes: W_ref of relative degree >= 3, and every static weight static
    (W_grade and W_na included, which the pre-flight used to let through to the synthesis)."""
    import pytest

    from ulmlpv.config.schema import TransferFunction, WeightsConfig
    from ulmlpv.errors import ConfigError

    WeightsConfig().check_shapes()
    with pytest.raises(ConfigError, match="W_ref: relative degree"):
        WeightsConfig(W_ref=TransferFunction(num=[1.0], den=[1.0, 1.0])).check_shapes()
    for name in ("W_d", "W_grade", "W_na"):
        with pytest.raises(ConfigError, match=f"{name}: must be a static gain"):
            WeightsConfig(**{name: TransferFunction(num=[1.0], den=[1.0, 1.0])}).check_shapes()
