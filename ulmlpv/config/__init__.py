"""Scenario configuration: schema (pydantic) and loader (YAML, extends, overrides)."""

from ulmlpv.config.loader import LoadedScenario, load_scenario, parse_override, section

__all__ = ["LoadedScenario", "load_scenario", "parse_override", "section"]
