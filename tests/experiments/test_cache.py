import json
import multiprocessing as mp
import time

import numpy as np
import pytest

from ulmlpv.errors import CacheError
from ulmlpv.experiments.cache import Cache, cache_key
from ulmlpv.io import load_npz, save_npz


def test_key_stable_and_order_independent():
    a = cache_key("synth", {"ulm": {"alpha": 5.0, "form": "feedforward"}, "x": [1, 2]}, {"identify": "k1"})
    b = cache_key("synth", {"x": [1, 2], "ulm": {"form": "feedforward", "alpha": 5.0}}, {"identify": "k1"})
    assert a == b and len(a) == 64


@pytest.mark.parametrize(
    "change",
    [
        lambda: cache_key("simulate", {"ulm": {"alpha": 5.0}}, {"identify": "k1"}),
        lambda: cache_key("synth", {"ulm": {"alpha": 5.000001}}, {"identify": "k1"}),
        lambda: cache_key("synth", {"ulm": {"alpha": 5.0}}, {"identify": "k2"}),
        lambda: cache_key("synth", {"ulm": {"alpha": 5.0}}, {}),
        lambda: cache_key("synth", {"ulm": {"alpha": 5.0, "form": "x"}}, {"identify": "k1"}),
    ],
)
def test_any_relevant_change_changes_key(change):
    assert change() != cache_key("synth", {"ulm": {"alpha": 5.0}}, {"identify": "k1"})


def test_key_depends_on_package_version_and_the_stage_code(monkeypatch):
    import ulmlpv.experiments.cache as c

    k1 = cache_key("synth", {"a": 1})
    monkeypatch.setattr(c, "__version__", "99.0")
    assert cache_key("synth", {"a": 1}) != k1
    monkeypatch.undo()
    assert cache_key("synth", {"a": 1}) == k1
    monkeypatch.setattr(c, "stage_code_hash", lambda stage: "0" * 64)  # other code (test_code_hash.py)
    assert cache_key("synth", {"a": 1}) != k1


def test_stage_sections_drive_the_key(paper_yaml):
    from ulmlpv.config import load_scenario
    from ulmlpv.experiments.stages import stage_config

    base = load_scenario(paper_yaml)
    runs_changed = load_scenario(paper_yaml, ["compare.runs=77"])
    alpha_changed = load_scenario(paper_yaml, ["ulm.alpha=7"])
    k = lambda s, st: cache_key(st, stage_config(s, st))  # noqa: E731
    assert k(base, "synth") == k(runs_changed, "synth")  # compare settings do not touch synthesis
    assert k(base, "compare") != k(runs_changed, "compare")
    assert k(base, "synth") != k(alpha_changed, "synth")


def _writer(root, key, tag, delay):
    cache = Cache(root)

    def write(folder):
        time.sleep(delay)
        save_npz(folder / "a.npz", x=np.arange(1000) * float(tag))
        (folder / "tag.json").write_text(json.dumps({"tag": tag}))
        return {"summary": {"tag": tag}}

    entry = cache.publish(key, "synth", write)
    return json.loads((entry.path / "tag.json").read_text())["tag"]


def test_two_concurrent_writers_publish_one_complete_entry(tmp_path):
    key = "f" * 64
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        tags = pool.starmap(_writer, [(tmp_path, key, 1, 0.3), (tmp_path, key, 2, 0.3)])
    assert tags[0] == tags[1]  # both see the one published entry
    cache = Cache(tmp_path)
    assert [e.key for e in cache.entries()] == [key]
    assert cache.verify().corrupt == []
    assert not any((tmp_path / ".tmp").iterdir())  # the loser cleaned up
    x = load_npz(cache.get(key).path / "a.npz")["x"]
    assert x[1] == float(tags[0])


def _compute_once(root, key, counter_file):
    cache = Cache(root)

    def write(folder):
        with open(counter_file, "a") as f:
            f.write("x")
        time.sleep(0.5)
        (folder / "v.json").write_text("1")

    _, hit = cache.get_or_compute(key, "synth", write)
    return hit


def test_identical_work_is_computed_once_under_the_lock(tmp_path):
    counter = tmp_path / "count"
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        hits = pool.starmap(_compute_once, [(tmp_path / "c", "e" * 64, counter)] * 2)
    assert counter.read_text() == "x"
    assert sorted(hits) == [False, True]


def _entry(tmp_path, key="a" * 64):
    cache = Cache(tmp_path)
    e = cache.publish(key, "synth", lambda d: save_npz(d / "x.npz", x=np.linspace(0, 1, 5000)))
    return cache, e


def test_verify_catches_truncated_file(tmp_path):
    cache, e = _entry(tmp_path)
    f = e.path / "x.npz"
    f.write_bytes(f.read_bytes()[:100])
    rep = cache.verify()
    assert rep.corrupt and rep.corrupt[0][0] == e.key and "x.npz" in rep.corrupt[0][1]


def test_verify_catches_edited_file_of_same_size(tmp_path):
    cache, e = _entry(tmp_path)
    f = e.path / "x.npz"
    b = bytearray(f.read_bytes())
    b[-10] ^= 0xFF
    f.write_bytes(bytes(b))
    assert cache.verify().corrupt[0][1] == "x.npz hash mismatch"


def test_corrupt_entry_is_recomputed_not_loaded(tmp_path):
    cache, e = _entry(tmp_path)
    (e.path / "x.npz").write_bytes(b"garbage")
    warnings = []
    assert cache.get(e.key, warn=warnings.append) is None
    assert "corrupt" in warnings[0]
    calls = []
    entry, hit = cache.get_or_compute(e.key, "synth", lambda d: calls.append(1) or save_npz(d / "x.npz", x=[1.0]))
    assert not hit and calls == [1] and cache.verify().corrupt == []


def test_entry_without_meta_is_invisible(tmp_path):
    cache = Cache(tmp_path)
    (tmp_path / ("b" * 64)).mkdir(parents=True)
    assert cache.get("b" * 64) is None
    assert cache.verify().incomplete == ["b" * 64]


def test_failed_writer_leaves_nothing(tmp_path):
    cache = Cache(tmp_path)

    def boom(folder):
        (folder / "half.json").write_text("{")
        raise RuntimeError("solver died")

    with pytest.raises(RuntimeError):
        cache.publish("c" * 64, "synth", boom)
    assert cache.get("c" * 64) is None
    assert not any((tmp_path / ".tmp").iterdir())


def test_no_pickle_in_npz(tmp_path):
    with pytest.raises(CacheError):
        save_npz(tmp_path / "o.npz", x=np.array([{"a": 1}], dtype=object))


def test_synthesis_keys_depend_only_on_what_each_design_reads(paper_yaml):
    from ulmlpv.config import load_scenario
    from ulmlpv.experiments.stages import synth_config

    def keys(*overrides):
        ld = load_scenario(paper_yaml, list(overrides))
        return {n: cache_key("synth", synth_config(ld, n)) for n in ("lpv_ulm", "lpv_only")}

    base = keys()
    other_alpha = keys("ulm.alpha=8")
    assert other_alpha["lpv_only"] == base["lpv_only"]  # the LPV-only design does not read the ULM
    assert other_alpha["lpv_ulm"] != base["lpv_ulm"]
    assert keys("ulm.ip_kp=2")["lpv_ulm"] == base["lpv_ulm"]  # baseline gains are not design inputs
    # with alpha scheduled, one synthesis serves every alpha in the range: tuning needs no re-synthesis
    s5 = keys("ulm.schedule_alpha=true", "ulm.alpha=5")
    s8 = keys("ulm.schedule_alpha=true", "ulm.alpha=8")
    assert s5["lpv_ulm"] == s8["lpv_ulm"] != base["lpv_ulm"]
    assert keys("design.speed_range=[2, 40]")["lpv_only"] != base["lpv_only"]
