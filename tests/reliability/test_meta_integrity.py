"""What a cache hit serves is hashed content: ``meta.json`` (the stage's summary, config, file
list) carries the sha256 of the rest of it, and an entry whose metadata was edited in any field
is refused, reported by ``cache verify`` and recomputed."""

import copy
import json

from conftest import ROOT, run_cli

from ulmlpv.experiments.cache import META_HASH, Cache, meta_sha256

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"
SUMMARY = {"mae": 0.03094, "runs": [{"mae": 0.031, "ok": True, "name": "lpv_ulm", "n": 20}],
           "gate": {"fail_below": 30.0, "passed": None}, "note": "x"}


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, (*path, i))
    yield path


def _edits(value):
    """Changed spellings of one value, each a different JSON document."""
    if isinstance(value, bool):
        return [not value, int(value)]
    if isinstance(value, (int, float)):
        return [value * 10 + 1, str(value)]
    if isinstance(value, str):
        return [value + "0", None]
    if value is None:
        return [0]
    return [None, type(value)()] if value else [None]  # replaced, or emptied


def _publish(cache, key):
    def write(folder):
        (folder / "runs.json").write_text("[]")
        return {"summary": copy.deepcopy(SUMMARY), "config": {"seed": 11, "runs": [1, 2]}, "upstream": {}}

    entry = cache.publish(key, "simulate", write, replace=True)
    Cache.release_all()
    return entry


def _set(meta, path, value):
    node = meta
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def test_every_edit_of_every_metadata_field_is_refused(tmp_path):
    cache = Cache(tmp_path / "cache")
    key = "e" * 64
    meta = json.loads((_publish(cache, key).path / "meta.json").read_text())
    assert meta[META_HASH] == meta_sha256(meta)
    paths = [p for p in _leaves(meta) if p and p != (META_HASH,)]
    assert ("summary", "runs", 0, "mae") in paths and ("files", "runs.json", "sha256") in paths
    tried = 0
    for path in paths:
        node = meta
        for p in path:
            node = node[p]
        for value in _edits(node):
            entry = _publish(cache, key)
            edited = json.loads((entry.path / "meta.json").read_text())
            _set(edited, path, value)
            (entry.path / "meta.json").write_text(json.dumps(edited, indent=1))
            reasons = dict(cache.verify().corrupt)
            assert key in reasons, (path, value)
            assert cache.get(key) is None, (path, value)  # refused and moved aside, never served
            tried += 1
    # a field added, and the hash field itself removed
    for change in ({"summary_extra": 1}, {META_HASH: None}):
        entry = _publish(cache, key)
        edited = {**json.loads((entry.path / "meta.json").read_text()), **change}
        (entry.path / "meta.json").write_text(json.dumps(edited))
        assert cache.get(key) is None
    assert tried > len(paths)
    assert (tmp_path / "cache" / ".corrupt").is_dir()


def test_an_edited_summary_is_recomputed_not_served(tmp_path):
    first = run_cli("simulate", SCEN, "--results-dir", tmp_path, "--format", "json")
    assert first.returncode == 0, first.stderr[-2000:]
    out = json.loads(first.stdout)
    for stage, field, value in (("simulate", ("runs", 0, "mae"), 8.2453), ("identify", ("mass_kg",), 1.0)):
        meta_path = next(ROOT / s["path"] for s in out["stages"] if s["stage"] == stage) / "meta.json"
        meta = json.loads(meta_path.read_text())
        _set(meta["summary"], field, value)
        meta_path.write_text(json.dumps(meta, indent=1))
    ver = run_cli("cache", "verify", "--results-dir", tmp_path, "--format", "json")
    assert ver.returncode == 1
    corrupt = json.loads(ver.stdout)["corrupt"]
    assert len(corrupt) == 2 and all("meta.json was changed" in c["reason"] for c in corrupt)
    again = run_cli("simulate", SCEN, "--results-dir", tmp_path, "--format", "json")
    assert again.returncode == 0, again.stderr[-2000:]
    assert json.loads(again.stdout)["runs"] == out["runs"]  # recomputed to the true numbers
    assert "corrupt" in again.stderr


def test_a_symlink_to_identical_bytes_is_refused(tmp_path):
    cache = Cache(tmp_path / "cache")
    entry = _publish(cache, "f" * 64)
    copy_ = tmp_path / "elsewhere.json"
    copy_.write_bytes((entry.path / "runs.json").read_bytes())
    (entry.path / "runs.json").unlink()
    (entry.path / "runs.json").symlink_to(copy_)
    assert "symbolic link" in dict(cache.verify().corrupt)["f" * 64]
    assert cache.get("f" * 64) is None
