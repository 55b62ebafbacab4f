"""--force never destroys a good entry first; readers survive clear and --force."""

import json
import subprocess
import sys
import textwrap

import pytest
from conftest import ROOT, run_cli
from userplant import env, scenario, write_plant

from ulmlpv.errors import NumericalError
from ulmlpv.experiments.cache import Cache


def _write(tag):
    def write(folder):
        (folder / "data.txt").write_text(tag)
        return {"tag": tag}
    return write


def test_failed_force_keeps_the_old_entry(tmp_path):
    cache = Cache(tmp_path)
    entry, hit = cache.get_or_compute("k" * 64, "x", _write("old"))

    def failing(folder):
        (folder / "data.txt").write_text("half")
        raise NumericalError("recompute failed")

    with pytest.raises(NumericalError):
        cache.get_or_compute("k" * 64, "x", failing, force=True)
    again = Cache(tmp_path).get("k" * 64)
    assert again is not None and (again.path / "data.txt").read_text() == "old"
    assert Cache(tmp_path).verify().corrupt == []


def test_force_replaces_atomically(tmp_path):
    cache = Cache(tmp_path)
    cache.get_or_compute("k" * 64, "x", _write("old"))
    entry, hit = cache.get_or_compute("k" * 64, "x", _write("new"), force=True)
    assert not hit and (entry.path / "data.txt").read_text() == "new"
    assert [p.name for p in (tmp_path / ".tmp").iterdir()] == []


READER = textwrap.dedent("""
    import sys, time
    from ulmlpv.experiments.cache import Cache
    c = Cache(sys.argv[1])
    e = c.get(sys.argv[2])
    print("ready", flush=True)
    sys.stdin.readline()
    print((e.path / "data.txt").read_text(), flush=True)
""")


def test_clear_keeps_an_entry_a_running_command_uses(tmp_path):
    key = "a" * 64
    Cache(tmp_path / "cache").get_or_compute(key, "simulate", _write("payload"))
    getattr(Cache, "release_all", lambda: None)()  # this process is done with it; the reader below is the user
    reader = subprocess.Popen([sys.executable, "-c", READER, str(tmp_path / "cache"), key], cwd=ROOT,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert reader.stdout.readline().strip() == "ready"
    res = run_cli("cache", "clear", "--stage", "simulate", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {"status": "ok", "removed": 0, "kept_in_use": 1}
    out, _ = reader.communicate("go\n", timeout=30)
    assert reader.returncode == 0 and out.strip() == "payload"
    # once the reader has exited, clear removes it
    res = run_cli("cache", "clear", "--results-dir", tmp_path, "--format", "json")
    assert json.loads(res.stdout)["removed"] == 1


FORCER = textwrap.dedent("""
    import sys, time
    from ulmlpv.experiments.cache import Cache
    def write(folder):
        time.sleep(0.4)
        (folder / "data.txt").write_text("forced " + sys.argv[3])
    e, hit = Cache(sys.argv[1]).get_or_compute(sys.argv[2], "x", write, force=True)
    print((e.path / "data.txt").read_text(), flush=True)
""")

WATCHER = textwrap.dedent("""
    import sys, time
    from ulmlpv.experiments.cache import Cache
    c = Cache(sys.argv[1])
    t_end = time.time() + float(sys.argv[3])
    misses = reads = 0
    while time.time() < t_end:
        e = c.get(sys.argv[2])
        if e is None:
            misses += 1
            continue
        try:
            (e.path / "data.txt").read_text()
            reads += 1
        except OSError:
            misses += 1
        getattr(Cache, "release_all", lambda: None)()  # each get is a fresh reader
    print(misses, reads)
""")


def test_concurrent_force_of_one_key_all_succeed_and_readers_never_miss(tmp_path):
    key = "b" * 64
    Cache(tmp_path).get_or_compute(key, "x", _write("first"))
    watcher = subprocess.Popen([sys.executable, "-c", WATCHER, str(tmp_path), key, "4"], cwd=ROOT,
                               stdout=subprocess.PIPE, text=True)
    procs = [subprocess.Popen([sys.executable, "-c", FORCER, str(tmp_path), key, str(i)], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(4)]
    outs = [p.communicate(timeout=60) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert out.startswith("forced ")
    misses, reads = map(int, watcher.communicate(timeout=60)[0].split())
    assert misses == 0 and reads > 0
    rep = Cache(tmp_path).verify()
    assert rep.corrupt == [] and rep.ok == [key]


def test_failed_force_run_keeps_the_entry(tmp_path):
    """End to end: a --force run that fails (a plant fault) leaves the cached result usable."""
    from userplant import GOOD

    # fails at run time when asked through the environment (which is not part of any key)
    body = GOOD.replace("        self.t += dt\n", "        self.t += dt\n"
                        "        if os.environ.get('TOY_FAIL') and self.t > 1:\n"
                        "            raise RuntimeError('boom')\n")
    write_plant(tmp_path, body)
    sc = scenario(tmp_path)
    args = ("simulate", sc, "--results-dir", tmp_path / "res", "--format", "json")
    first = run_cli(*args, env=env(tmp_path))
    assert first.returncode == 0, first.stderr
    forced = run_cli(*args, "--force", env=env(tmp_path, TOY_FAIL=1))
    assert forced.returncode == 3, forced.stderr
    again = run_cli(*args, env=env(tmp_path))
    assert again.returncode == 0, again.stderr
    assert all(s["cache_hit"] for s in json.loads(again.stdout)["stages"])
    assert json.loads(again.stdout)["runs"] == json.loads(first.stdout)["runs"]
