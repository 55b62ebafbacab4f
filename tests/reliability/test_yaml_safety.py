"""The scenario loader is safe and bounded.

* Only the safe YAML loader: python tags are refused (exit 2) and run nothing;
  the package source contains no pickle loading, unsafe YAML loading, eval or exec.
* Alias bombs ("billion laughs"), recursive aliases and deep nesting are refused
  within a second, as a ConfigError naming file and line.
* File-system oddities (directory, symlink loop, broken symlink, /dev/zero refused by type, an
  oversize file, odd ``extends:`` targets) and duplicate keys are ConfigErrors.
* Regressions of bugs found by the fuzzing in ``test_scenario_fuzz.py``.
"""

from __future__ import annotations

import io
import re
import time
import tokenize
from pathlib import Path

import pytest
from conftest import run_cli

from ulmlpv.config import load_scenario, parse_override
from ulmlpv.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "ulmlpv"
HEAD = "extends: default\nname: t\n"


def _cli(*args, cwd, timeout=60):
    return run_cli(*args, cwd=cwd, env={"PYTHONDONTWRITEBYTECODE": "1"}, timeout=timeout)


def _refused(f: Path, *fragments: str, seconds: float = 1.0) -> str:
    """load_scenario(f) raises ConfigError (nothing else) within `seconds`; returns the message."""
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    elapsed = time.perf_counter() - t0
    msg = info.value.render()
    assert elapsed < seconds, f"took {elapsed:.2f}s: {msg}"
    assert str(f) in msg or repr(str(f)) in msg, msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    return msg


def _assert_cli_exit_2(res, results: Path, *fragments: str):
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stdout + res.stderr
    assert res.stderr.startswith("error:"), res.stderr
    for frag in fragments:
        assert frag in res.stderr, (frag, res.stderr)
    assert not results.exists(), "nothing may be written for a bad scenario"


# ----------------------------------------------------------------------------- python tags
def _python_tags(canary: Path) -> dict[str, str]:
    cmd = f"['touch {canary}']"
    return {
        "object": "!!python/object:os.system {}",
        "object_apply": f"!!python/object/apply:os.system {cmd}",
        "object_new": f"!!python/object/new:os.system {cmd}",
        "name": "!!python/name:os.system",
        "module": "!!python/module:os",
        "tuple": "!!python/tuple [1, 2]",
        "bytes": "!!python/bytes 'AAAA'",
        "str": "!!python/str x",
        "complex": "!!python/complex 1+2j",
        "long_form": f"!<tag:yaml.org,2002:python/object/apply:os.system> {cmd}",
        "local_tag": "!mytag 5",
    }


@pytest.mark.parametrize("tag", sorted(_python_tags(Path("x"))))
def test_python_and_unknown_tags_are_refused_and_run_nothing(tmp_path, tag):
    canary = tmp_path / "CANARY"
    snippet = _python_tags(canary)[tag]
    for text in (HEAD + f"ulm:\n  alpha: {snippet}\n", HEAD + f"description: {snippet}\n", f"{snippet}\n"):
        f = tmp_path / "s.yaml"
        f.write_text(text)
        msg = _refused(f, "not valid YAML")
        assert re.search(re.escape(str(f)) + r":\d+:", msg), "the line of the tag is named"
        assert not canary.exists()


def test_tag_directive_cannot_smuggle_a_python_tag(tmp_path):
    canary = tmp_path / "CANARY"
    f = tmp_path / "s.yaml"
    f.write_text(f"%TAG !p! tag:yaml.org,2002:python/\n---\nextends: default\n"
                 f"ulm: !p!object/apply:os.system ['touch {canary}']\n")
    _refused(f, "not valid YAML")
    assert not canary.exists()


def test_cli_refuses_python_tag_with_exit_2(tmp_path):
    canary = tmp_path / "CANARY"
    f = tmp_path / "s.yaml"
    f.write_text(HEAD + f"ulm: !!python/object/apply:os.system ['touch {canary}']\n")
    results = tmp_path / "results"
    _assert_cli_exit_2(_cli("synth", f, "--results-dir", results, cwd=tmp_path), results, "not valid YAML", ":3")
    res = _cli("config", "show", f, cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.startswith("error:") and "Traceback" not in res.stderr
    assert not canary.exists()


@pytest.mark.parametrize("value", ["!!python/object/apply:os.system ['true']", "!!python/name:os.system", "&a [*a]"])
def test_set_values_use_the_safe_guarded_loader(value):
    with pytest.raises(ConfigError, match="not valid YAML"):
        parse_override(f"ulm.alpha={value}")


# ----------------------------------------------------------------------------- source grep
_FORBIDDEN = [
    (r"\bimport (pickle|cPickle|_pickle|dill|shelve|marshal|joblib)\b", "pickle-like module imported"),
    (r"\bfrom (pickle|cPickle|_pickle|dill|shelve|marshal|joblib)\b", "pickle-like module imported"),
    (r"\bpickle \. loads?\b", "pickle.load"),
    (r"\bread_pickle\b", "pandas read_pickle"),
    (r"\ballow_pickle = True\b", "allow_pickle=True"),
    (r"\byaml \. (unsafe_load|unsafe_load_all|full_load|full_load_all)\b", "unsafe YAML load"),
    (r"\b(UnsafeLoader|FullLoader|UnsafeConstructor|FullConstructor)\b", "unsafe YAML loader"),
    (r"\byaml \. Loader\b", "yaml.Loader (not the safe one)"),
]
_YAML_LOAD = re.compile(r"\byaml \. load(_all)? \(")


def _logical_lines(src: str) -> list[tuple[int, list[tokenize.TokenInfo]]]:
    """Code tokens per logical line, without comments and string literals (prose never matches)."""
    out, cur = [], []
    skip = (tokenize.COMMENT, tokenize.STRING, tokenize.NL, tokenize.INDENT, tokenize.DEDENT, tokenize.ENCODING)
    fstring = tuple(getattr(tokenize, n) for n in ("FSTRING_START", "FSTRING_MIDDLE", "FSTRING_END")
                    if hasattr(tokenize, n))
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type in (tokenize.NEWLINE, tokenize.ENDMARKER):
            if cur:
                out.append((cur[0].start[0], cur))
            cur = []
        elif tok.type not in skip + fstring:
            cur.append(tok)
    return out


def unsafe_uses(src: str) -> list[tuple[int, str]]:
    found = []
    for lineno, toks in _logical_lines(src):
        code = " ".join(t.string for t in toks)
        for pattern, what in _FORBIDDEN:
            if re.search(pattern, code):
                found.append((lineno, what))
        if _YAML_LOAD.search(code) and "SafeLoader" not in code:
            found.append((lineno, "yaml.load without SafeLoader"))
        for i, t in enumerate(toks):  # bare eval( / exec( builtins, not obj.eval( or tf_eval(
            if (t.type == tokenize.NAME and t.string in ("eval", "exec") and i + 1 < len(toks)
                    and toks[i + 1].string == "("):
                if not (i > 0 and toks[i - 1].string == "."):
                    found.append((lineno, f"{t.string}("))
    return found


def test_checker_is_precise():
    flagged = {
        "import pickle": 1, "from pickle import loads": 1, "x = pickle.load(f)": 1, "import dill": 1,
        "np.load(p, allow_pickle=True)": 1, "yaml.load(s)": 1, "yaml.load(s, Loader=yaml.Loader)": 2,
        "yaml.unsafe_load(s)": 1, "yaml.full_load(s)": 1, "eval(s)": 1, "exec(code)": 1, "pd.read_pickle(p)": 1,
    }
    for src, n in flagged.items():
        assert len(unsafe_uses(src + "\n")) == n, (src, unsafe_uses(src + "\n"))
    clean = [
        '"""No pickle anywhere; never yaml.load( or eval( here."""',
        "# import pickle; eval(x)",
        "np.load(p, allow_pickle=False)",
        "yaml.load(s, Loader=yaml.SafeLoader)",
        "yaml.safe_load(s)",
        "y = tf_eval(num, den, w)",
        "model.eval(x)",
        "msg = f'no pickle {x}'",
    ]
    for src in clean:
        assert unsafe_uses(src + "\n") == [], (src, unsafe_uses(src + "\n"))


def test_package_source_loads_no_pickle_and_evaluates_no_code():
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 10
    bad = []
    for f in files:
        for lineno, what in unsafe_uses(f.read_text(encoding="utf-8")):
            bad.append(f"{f.relative_to(ROOT)}:{lineno}: {what}")
    assert not bad, "\n".join(bad)


# ----------------------------------------------------------------------------- alias bombs
def _laughs(levels=9, width=10, seq=True) -> str:
    out = ["extends: default", "lol0: &lol0 " + ("[" + ", ".join(["lol"] * width) + "]" if seq else "lol")]
    for i in range(1, levels + 1):
        items = [f"*lol{i - 1}"] * width
        body = "[" + ", ".join(items) + "]" if seq else "{" + ", ".join(f"k{j}: {x}" for j, x in enumerate(items)) + "}"
        out.append(f"lol{i}: &lol{i} {body}")
    return "\n".join(out) + "\n"


BOMBS = {
    "billion_laughs_lists": _laughs(),
    "billion_laughs_mappings": _laughs(seq=False),
    "bomb_in_a_section": HEAD + "simulation:\n  files: &f0 [a, a, a, a, a, a, a, a]\n"
    + "".join(f"  controllers: &f{i} [{', '.join([f'*f{i - 1}'] * 8)}]\n" for i in range(1, 2))
    + "x1: &x1 [" + ", ".join(["*f0"] * 50) + "]\n"
    + "".join(f"x{i}: &x{i} [" + ", ".join([f"*x{i - 1}"] * 50) + "]\n" for i in range(2, 8)),
    "merge_key_bomb": "extends: default\nm0: &m0 {a: 1, b: 2}\n"
    + "".join(f"m{i}: &m{i} {{<<: [{', '.join([f'*m{i - 1}'] * 12)}], k{i}: 1}}\n" for i in range(1, 12)),
    "alias_as_keys": "extends: default\na0: &a0 [x, x, x, x, x, x, x, x, x, x]\n"
    + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 9))
    + "ulm: {? *a8 : 1}\n",
    "depth_by_alias_chain": "extends: default\nd0: &d0 " + "[" * 40 + "]" * 40 + "\n"
    + "".join(f"d{i}: &d{i} " + "[" * 40 + f"*d{i - 1}" + "]" * 40 + "\n" for i in range(1, 200)),
}


@pytest.mark.parametrize("name", sorted(BOMBS))
def test_alias_bomb_is_refused_fast(tmp_path, name):
    f = tmp_path / f"{name}.yaml"
    f.write_text(BOMBS[name])
    msg = _refused(f, "not valid YAML", seconds=1.0)
    assert "aliases are expanded" in msg, msg
    assert re.search(re.escape(str(f)) + r":\d+:", msg)


def test_cli_billion_laughs_exits_2_quickly(tmp_path):
    f = tmp_path / "lol.yaml"
    f.write_text(_laughs())
    results = tmp_path / "results"
    t0 = time.perf_counter()
    res = _cli("synth", f, "--results-dir", results, cwd=tmp_path, timeout=20)
    assert time.perf_counter() - t0 < 10
    _assert_cli_exit_2(res, results, "lol.yaml", "aliases are expanded")


@pytest.mark.parametrize(
    "text",
    [
        HEAD + "simulation:\n  files: &a [*a]\n",
        HEAD + "junk: &a {x: *a}\n",
        HEAD + "junk: &a {x: [1, {y: *a}]}\n",
        HEAD + "junk: &a {? *a : 1}\n",
        HEAD + "junk: &a {<<: *a}\n",
    ],
    ids=["list", "mapping", "nested", "key", "merge"],
)
def test_recursive_alias_is_refused(tmp_path, text):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    _refused(f, "not valid YAML", "recursive")


@pytest.mark.parametrize(
    "value",
    ["[" * 100_000 + "]" * 100_000, "{a: " * 20_000 + "1" + "}" * 20_000,
     "\n".join("  " * i + "-" for i in range(300)) + " 1"],
    ids=["flow_list", "flow_map", "block_list"],
)
def test_deep_nesting_is_refused_fast(tmp_path, value):
    f = tmp_path / "s.yaml"
    f.write_text(HEAD + "description:\n" + "\n".join("  " + line for line in value.split("\n")) + "\n")
    _refused(f, "nested deeper than", seconds=1.5)


def test_legitimate_anchors_and_merge_keys_still_work(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(
        HEAD
        + "design:\n  weights:\n    W_z2: &w {num: [0.02], den: [1.0]}\n    W_d: *w\n"
        + "simulation:\n  random: &r {v_min: 3, v_max: 20}\n"
        + "tune_alpha:\n  grid: [&g 2.5, *g, *g]\n"
        + "ulm:\n  <<: {alpha: 7.0, form: disturbance}\n  alpha: 9.0\n"
    )
    s = load_scenario(f).scenario
    assert s.design.weights.W_d.num == [0.02] and s.simulation.random.v_min == 3
    assert s.tune_alpha.grid == [2.5, 2.5, 2.5]
    assert s.ulm.alpha == 9.0 and s.ulm.form == "disturbance", "an explicit key beats a merged one, no duplicate error"


def test_line_of_a_merged_key_is_reported(tmp_path):
    g = tmp_path / "t.yaml"  # the bad alpha comes in through a merge key: its line is the merged mapping's
    g.write_text(HEAD + "ulm:\n  <<: {alpha: -1}\n  form: feedforward\n")
    msg = _refused(g, "ulm.alpha", "greater than 0")
    assert f"{g}:4: ulm.alpha" in msg, msg


# ----------------------------------------------------------------------------- duplicate keys
@pytest.mark.parametrize(
    "text, where",
    [
        (HEAD + "ulm:\n  alpha: 3\n  alpha: 0\n", ":5: ulm.alpha: duplicate key (first given on line 4)"),
        (HEAD + "seed: 1\nulm: {}\nseed: 2\n", ":5: seed: duplicate key (first given on line 3)"),
        (HEAD + "ulm: {filter: {tau: 1, 'tau': 2}}\n", ":3: ulm.filter.tau: duplicate key"),
        (HEAD + "simulation:\n  files:\n  - {a: 1, a: 1}\n", "simulation.files.0.a: duplicate key"),
        ("extends: default\nextends: default\n", ":2: extends: duplicate key"),
    ],
)
def test_duplicate_key_is_an_error_naming_its_path(tmp_path, text, where):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    _refused(f, f"{f}{where}" if where.startswith(":") else where)


# ----------------------------------------------------------------------------- file system
def test_directory_and_symlink_to_directory(tmp_path):
    d = tmp_path / "adir.yaml"
    d.mkdir()
    _refused(d, "is a directory")
    link = tmp_path / "link.yaml"
    link.symlink_to(d)
    _refused(link, "is a directory")


def test_symlink_loop_and_broken_symlink(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.symlink_to(b)
    b.symlink_to(a)
    _refused(a, "loop of symbolic links")
    broken = tmp_path / "broken.yaml"
    broken.symlink_to(tmp_path / "nowhere.yaml")
    _refused(broken, "no such file", "symbolic link")
    results = tmp_path / "results"
    _assert_cli_exit_2(_cli("synth", a, "--results-dir", results, cwd=tmp_path), results, "a.yaml", "symbolic links")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_an_endless_device_is_refused_by_type_not_read():
    _refused(Path("/dev/zero"), "is a character device, not a regular file", seconds=2.0)


def test_oversize_file_is_refused(tmp_path):
    from ulmlpv.config.loader import MAX_FILE_BYTES

    f = tmp_path / "big.yaml"
    f.write_text(HEAD + "description: " + "x" * MAX_FILE_BYTES + "\n")
    _refused(f, "larger than")


def test_very_long_string_within_the_limit_loads(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(HEAD + "description: " + "x" * 900_000 + "\n")
    t0 = time.perf_counter()
    assert len(load_scenario(f).scenario.description) == 900_000
    assert time.perf_counter() - t0 < 10


@pytest.mark.parametrize(
    "target",
    ["a" * 300, "a/" * 3000 + "b", "adir", "loop", "\\0", "", "   ", "[default]", "{a: 1}", "7", "~"],
    ids=["long_name", "long_path", "directory", "symlink_loop", "nul", "empty", "blank", "list", "map", "int", "null"],
)
def test_odd_extends_targets_are_config_errors(tmp_path, target):
    (tmp_path / "adir").mkdir()
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    f = tmp_path / "s.yaml"
    value = '"\\0"' if target == "\\0" else (f"'{target}'" if target.strip() == "" else target)
    f.write_text(f"extends: {value}\nname: t\n")
    if target == "~":  # extends: null means no base
        assert load_scenario(f).scenario.name == "t"
        return
    _refused(f, "extends")


def test_extends_cycle_is_refused(tmp_path):
    (tmp_path / "a.yaml").write_text("extends: b\n")
    (tmp_path / "b.yaml").write_text("extends: a\n")
    _refused(tmp_path / "a.yaml", "extends", "deeper than")


# ----------------------------------------------------------------------------- regressions
@pytest.mark.parametrize(
    "text, fragments",
    [
        (HEAD + "seed: " + "1" * 5000 + "\n", [":3:", "not valid YAML", "4300 digits"]),  # was ValueError (exit 4)
        (HEAD + "description: 2020-13-45\n", [":3:", "2020-13-45", "month"]),  # was ValueError (exit 4)
        (HEAD + "description: 2001-12-" "14t21:59:43.10-99:00\n", [":3:", "not valid YAML"]),  # bad tz offset
        (HEAD + "simulation:\n  plant_dt: 1.0e-320\n", ["simulation", "whole multiple"]),  # was OverflowError
        (HEAD + "ulm:\n  alpha: " + "9" * 400 + "\n", ["ulm.alpha", "(400 digits)"]),  # message stays short
        ("\x00name: t\n", ["not valid YAML", "unacceptable character"]),  # reader error, still a ConfigError
    ],
    ids=["int_4300_digits", "bad_date", "bad_tz", "subnormal_plant_dt", "huge_int_message", "nul_char"],
)
def test_regressions_found_by_fuzzing(tmp_path, text, fragments):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    msg = _refused(f, *fragments)
    assert len(msg) < 2000, "a huge value must not flood the terminal"


def test_set_override_with_a_4300_digit_integer_is_a_config_error():
    with pytest.raises(ConfigError, match="--set"):
        parse_override("seed=" + "1" * 5000)


@pytest.mark.parametrize("text, line", [("vehicle: !!bool maybe\n", 1), ("name: x\nseed: !!timestamp nope\n", 2),
                                        ("seed: !!int twelve\n", 1), ("seed: !!float x1\n", 1)])
def test_explicitly_tagged_junk_is_a_config_error(tmp_path, text, line):
    from ulmlpv.config import load_scenario
    from ulmlpv.errors import ConfigError

    f = tmp_path / "t.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=rf"{f.name}:{line}: not valid YAML"):
        load_scenario(f)
