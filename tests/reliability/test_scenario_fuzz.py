"""Property-based fuzzing of scenario files.

Valid scenarios (``scenarios/paper.yaml``, ``configs/default.yaml`` and the fully
expanded output of ``ulmlpv config show scenarios/paper.yaml``) are mutated one
place at a time: wrong types, missing keys, out-of-range / NaN / inf / huge
numbers, empty lists, unknown keys at every depth, raw YAML snippets (tags,
aliases, dates, 5000-digit integers, deep nesting), non-UTF-8 bytes, duplicated
lines and truncation.

Every outcome must be a valid scenario or a :class:`ConfigError` that names the
file (and the key path, when the problem is a key); never another exception,
never a write, never slow. Most examples run in-process; a few go through the
real CLI in a subprocess.
"""

from __future__ import annotations

import copy
import functools
import os
import string
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ulmlpv.config import load_scenario
from ulmlpv.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SCENARIO_NAME = "fuzzed.yaml"
LOAD_SECONDS = 1.0  # one load, however hostile the file

FAST = settings(database=None, derandomize=True, deadline=None, max_examples=300, print_blob=True)
CLI = settings(
    database=None,
    derandomize=True,
    deadline=None,
    max_examples=30,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


# ----------------------------------------------------------------------------- bases
def _cli(*args, cwd, env=None, timeout=60):
    e = dict(os.environ)
    e.pop("ULMLPV_RESULTS_DIR", None)
    e["PYTHONDONTWRITEBYTECODE"] = "1"
    e.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "ulmlpv", *map(str, args)],
        cwd=cwd,
        env=e,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@functools.cache
def _bases() -> dict[str, dict]:
    expanded = _cli("config", "show", ROOT / "scenarios" / "paper.yaml", cwd=ROOT)
    assert expanded.returncode == 0, expanded.stderr
    return {
        "paper": yaml.safe_load((ROOT / "scenarios" / "paper.yaml").read_text()),
        "default": yaml.safe_load((ROOT / "configs" / "default.yaml").read_text()),
        "expanded": yaml.safe_load(expanded.stdout),
    }


def _all_paths(node, prefix=()):
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _all_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _all_paths(v, prefix + (i,))
    return out


#: Mappings whose keys are the user's own names (a new key there is a new entry, not an unknown key).
FREE_KEY_MAPPINGS = {("robustness", "cases")}


def _dict_paths(node, prefix=()):
    out = [prefix] if isinstance(node, dict) and prefix not in FREE_KEY_MAPPINGS else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _dict_paths(v, prefix + (k,))
    return out


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


# ----------------------------------------------------------------------------- values
RAW_TOKEN = "ZZRAWVALUEZZ"  # a plain scalar safe_dump writes unquoted, replaced by a raw snippet

RAW_SNIPPETS = [
    ".nan", ".NaN", ".inf", "-.inf", "1e999", "1.0e+999", "-1.0e+999", "'nan'", '"inf"', "infinity",
    "5.0e-324", "1.0e-320", "-0.0", "1.0e+308", "0x1F", "0o17", "0b101", "1_000", "+.5", "1" * 5000,
    "-" + "9" * 4400, "1" * 400, "2020-13-45", "2020-01-" "01", "2001-12-" "14t21:59:43.10-99:00", "~", "null",
    "''", "[]", "{}", "[[]]", "yes", "off", "!!float abc", "!!int 1.5", "!!binary '@@@'", "!!str 5",
    "!!set {a, b}", "!!omap [a: 1]", "!!timestamp nope", "!!bool maybe", "!custom 1", "!!python/tuple [1, 2]",
    "!!python/object:os.system {}", "!!python/object/apply:os.getcwd []", "!!python/name:os.system",
    "&x 1", "*nosuchanchor", "&r [*r]", "&m {k: *m}", "{a: 1, a: 2}", "[a, b", "{a: [1, 2}", "'unterminated",
    "[" * 70 + "]" * 70, "[" * 3000 + "]" * 3000, "{a: " * 80 + "1" + "}" * 80, '"\\0"', '"\\x00\\uffff"',
    '"' + "x" * 50_000 + '"', "? [a, b]", "{[a, b]: 1}", "{{a: 1}: 2}", "!!merge <<", "{<<: {a: 1}}",
    "{<<: [1, 2]}", "&b [x, x, x, x, x, x, x, x, x, x]",
]

_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(10**300), max_value=10**300),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 5e-324, 0.0, -0.0]),
    st.text(max_size=30),
    st.sampled_from(["nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999", "1e-999", "0x10", "5", ""]),
    st.just("L" * 20_000),
)
_junk = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(max_size=8), inner, max_size=3),
    ),
    max_leaves=12,
)
_deep_junk = st.integers(min_value=1, max_value=120).map(lambda n: functools.reduce(lambda a, _: [a], range(n), 1))


def _near_range(old):
    """Numbers just outside / wildly outside the range an old number lived in."""
    if isinstance(old, bool) or not isinstance(old, (int, float)):
        return st.nothing()
    cands = [-old, old * 1e6, old * 1e300 if isinstance(old, float) else old * 10**300, 0, -1, -1e-300]
    cands += [old + 1e-12, 1e308, 2**63, 2**64, -(2**63) - 1]
    return st.sampled_from(cands)


ASCII_KEY = string.ascii_letters + string.digits + "_-"
_unknown_key = st.one_of(
    st.text(alphabet=ASCII_KEY, max_size=20).map(lambda s: "zz" + s),
    st.text(alphabet=st.characters(categories=("L", "N")), min_size=1, max_size=10).map(lambda s: "zz_" + s),
    st.just("zz" + "k" * 120),
)


# ----------------------------------------------------------------------------- mutations
@dataclass
class Mutation:
    kind: str
    base: str
    path: tuple  # the key path the mutation touched (() for byte-level ones)
    data: bytes

    def __repr__(self):  # hypothesis prints this on failure: keep it readable
        head = self.data[:300]
        return f"Mutation({self.kind!r}, {self.base!r}, {self.path!r}, {len(self.data)} bytes: {head!r}...)"


KEY_KINDS = ("unknown", "replace", "delete", "raw")
BYTE_KINDS = ("bad_utf8", "dup_line", "truncate", "insert_byte")
ALL_KINDS = KEY_KINDS + BYTE_KINDS
BAD_UTF8 = [b"\xff", b"\xfe\xff", b"\xc3", b"\xe2\x82", b"\xed\xa0\x80", b"\xc0\xaf", b"\x80", b"\xf8\x88\x80\x80\x80"]


def _dump(doc) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=1_000_000)


@st.composite
def mutations(draw, kinds=ALL_KINDS):
    bases = _bases()
    base = draw(st.sampled_from(sorted(bases)))
    doc = copy.deepcopy(bases[base])
    kind = draw(st.sampled_from(kinds))
    path: tuple = ()
    raw = None
    if kind == "unknown":
        parent = draw(st.sampled_from(_dict_paths(doc)))
        key = draw(_unknown_key)
        _get(doc, parent)[key] = draw(st.one_of(_junk, _deep_junk))
        path = parent + (key,)
    elif kind in ("replace", "delete", "raw"):
        path = draw(st.sampled_from(_all_paths(doc)))
        holder = _get(doc, path[:-1])
        old = holder[path[-1]]
        if kind == "replace":
            holder[path[-1]] = draw(st.one_of(_junk, _deep_junk, _near_range(old), st.just([]), st.just({})))
        elif kind == "delete":
            del holder[path[-1]]
        else:
            holder[path[-1]] = RAW_TOKEN
            raw = draw(st.sampled_from(RAW_SNIPPETS))
    text = _dump(doc)
    if raw is not None:
        assert text.count(RAW_TOKEN) == 1
        text = text.replace(RAW_TOKEN, raw)
    data = text.encode("utf-8")
    if kind == "bad_utf8":
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.sampled_from(BAD_UTF8)) + data[at:]
    elif kind == "insert_byte":  # valid UTF-8, but maybe not valid YAML: NUL, tab, BOM, controls
        at = draw(st.integers(0, len(data)))
        ins = draw(st.sampled_from(["\x00", "\t", "\ufeff", "\x1b", "\r", "\u2028", "\x85", ":", "- ", "  ", "&", "*"]))
        data = data[:at] + ins.encode() + data[at:]
    elif kind == "dup_line":
        lines = data.splitlines(keepends=True)
        i = draw(st.integers(0, len(lines) - 1))
        lines.insert(i, lines[i])
        data = b"".join(lines)
    elif kind == "truncate":
        data = data[: draw(st.integers(0, len(data)))]
    return Mutation(kind, base, path, data)


def _write(tmp: Path, m: Mutation) -> Path:
    f = tmp / SCENARIO_NAME
    f.write_bytes(m.data)
    return f


def _dotted(path) -> str:
    return ".".join(str(p) for p in path)


def _related(a: str, b: str) -> bool:
    """One dotted path is a prefix of the other (a model validator reports the parent)."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _rows(message: str) -> list[tuple[str, str, str]]:
    """``invalid scenario`` rows as (source, dotted key, message)."""
    out = []
    for row in message.splitlines()[1:]:
        src, dotted, msg = row.strip().split(": ", 2)
        out.append((src, dotted, msg))
    return out


def _load_outcome(f: Path):
    t0 = time.perf_counter()
    try:
        loaded = load_scenario(f)
        err = None
    except ConfigError as exc:
        loaded, err = None, exc
    # any other exception propagates: a bug
    elapsed = time.perf_counter() - t0
    assert elapsed < LOAD_SECONDS, f"loading took {elapsed:.2f}s"
    return loaded, err


def _check(m: Mutation) -> None:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        f = _write(tmp, m)
        loaded, err = _load_outcome(f)
        assert sorted(os.listdir(tmp)) == [SCENARIO_NAME], "loading must not write anything"

        if err is None:
            # a valid scenario: its resolved form (what `config show` prints) is valid and a fixed point
            g = tmp / "resolved.yaml"
            g.write_text(_dump(loaded.scenario.model_dump(mode="json")))
            again = load_scenario(g)
            assert again.scenario == loaded.scenario
            assert m.kind not in ("unknown", "bad_utf8"), "this mutation is always invalid"
            return

        msg = err.render()
        assert str(f) in msg, msg
        assert "Traceback" not in msg
        if m.kind == "bad_utf8":
            assert "not valid UTF-8" in msg and f"{f}:" in msg
        if "not valid YAML" in msg:  # refused before any key is looked at (too deep, bad tag...): a line
            assert msg.startswith(f"{f}:") and msg.split(":")[1].isdigit(), msg
        elif m.kind == "unknown":
            dotted = _dotted(m.path)
            assert "unknown key" in msg and dotted in msg, msg
            key = m.path[-1]
            if len(key) < 100 and all(c in ASCII_KEY for c in key):  # the row points at the key's line
                (src,) = [s for s, dk, _ in _rows(msg) if dk == dotted]
                line = int(src.rsplit(":", 1)[1])
                assert key in m.data.decode().splitlines()[line - 1]
        if m.kind in KEY_KINDS and msg.startswith("invalid scenario"):
            # deleting a list item shifts the later ones: the problem is then the list's
            where = m.path[:-1] if m.kind == "delete" and isinstance(m.path[-1], int) else m.path
            for _src, dotted, row in _rows(msg):
                # a check across sections names every key it involves in its message
                assert _related(dotted, _dotted(where)) or _dotted(where) in row, (dotted, m.path, msg)
        if m.kind in KEY_KINDS and m.path[:1] == ("extends",) and not msg.startswith("invalid scenario"):
            assert "extends" in msg or "not valid YAML" in msg, msg


# ----------------------------------------------------------------------------- properties
def _m(kind, base, path, text):
    return Mutation(kind, base, path, text.encode() if isinstance(text, str) else text)


@FAST
@given(mutations())
# regressions pinned from the bugs this fuzzing found (each was an exit-4 crash or a hang):
@example(_m("raw", "paper", ("seed",), "extends: default\nseed: " + "1" * 5000 + "\n"))  # ValueError, int digits
@example(_m("raw", "paper", ("description",), "extends: default\ndescription: 2020-13-45\n"))  # ValueError, date
@example(_m("raw", "paper", ("description",), "extends: default\ndescription: " + "[" * 5000 + "]" * 5000))
@example(_m("raw", "paper", ("simulation", "files"), "extends: default\nsimulation:\n  files: &a [*a]\n"))
@example(_m("raw", "paper", ("simulation", "plant_dt"), "extends: default\nsimulation:\n  plant_dt: 1.0e-320\n"))
@example(_m("raw", "paper", ("extends",), "extends: " + "a" * 300 + "\n"))  # OSError, name too long
@example(_m("raw", "default", ("ulm", "alpha"), "ulm:\n  alpha: 3\n  alpha: 0\n"))  # duplicate key won silently
def test_mutated_scenario_loads_or_raises_config_error(m):
    _check(m)


@settings(FAST, max_examples=60)
@given(mutations(kinds=("unknown",)))
def test_unknown_key_at_any_depth_is_named_with_its_path(m):
    _check(m)


def _assert_clean_cli_failure(res, f: Path):
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stdout + res.stderr
    assert res.stderr.startswith("error:"), res.stderr
    assert str(f) in res.stderr, res.stderr


def _cli_env(tmp: Path) -> dict:
    return {"ULMLPV_RESULTS_DIR": str(tmp / "env-results")}


@CLI
@given(mutations())
def test_cli_config_show_exits_0_or_2_without_traceback(m):
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        f = _write(tmp, m)
        res = _cli("config", "show", f, cwd=tmp, env=_cli_env(tmp))
        assert res.returncode in (0, 2), (res.returncode, res.stderr)
        assert "Traceback" not in res.stdout + res.stderr
        if res.returncode == 2:
            _assert_clean_cli_failure(res, f)
            assert res.stdout == ""
        else:
            assert res.stderr == ""
            assert load_scenario(f).scenario.model_dump(mode="json") == yaml.safe_load(res.stdout)
        assert sorted(os.listdir(tmp)) == [SCENARIO_NAME], "config show must not write anything"


@CLI
@given(mutations())
def test_cli_synth_on_invalid_scenario_exits_2_and_writes_nothing(m):
    """A real CLI process per example (30 of them, about 40 s: the exit code, stderr and the empty
    results folder are what is tested, so it cannot run in-process)."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        f = _write(tmp, m)
        try:
            load_scenario(f)
        except ConfigError as exc:
            expected = exc.render()
        else:  # valid: make it invalid (synth on a valid scenario may run for minutes)
            m = Mutation(m.kind, m.base, m.path, m.data.rstrip(b"\n") + b"\nzz_not_a_section: 1\n")
            f = _write(tmp, m)
            try:
                load_scenario(f)
            except ConfigError as exc:
                expected = exc.render()
            else:
                raise AssertionError("an unknown top-level key must be refused")
        results = tmp / "results"
        res = _cli("synth", f, "--results-dir", results, "--quiet", cwd=tmp, env=_cli_env(tmp))
        _assert_clean_cli_failure(res, f)
        assert res.stderr == f"error: {expected}\n", "the CLI must print the library's message"
        assert not results.exists() and not (tmp / "env-results").exists()
        assert sorted(os.listdir(tmp)) == [SCENARIO_NAME]
