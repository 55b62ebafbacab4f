"""Load a scenario: YAML (safe loader only) -> ``extends`` -> ``--set`` overrides -> validation.

Every failure is a :class:`~ulmlpv.errors.ConfigError` whose message names the
file, the line where known, the dotted key path, what was expected and what
was found. Nothing is written while loading.

**Relative paths** (one rule, applied to ``extends:``, ``simulation.files`` and
``nominal.file``): a path written in a scenario file is relative to the folder of the
file that writes it (the scenario, or the ``extends:`` target that sets the key); a
path given on the command line (``--set``, ``--profile``) is relative to the current
working directory. The loader makes every such path absolute, so a scenario means the
same files from any working directory.

**extends: confinement**: a target must be a ``.yaml``/``.yml`` file inside the folder
of the scenario named on the command line, the configs folder
(:func:`default_config_dir`), the project's own ``configs/``, or a folder listed in
``$ULMLPV_EXTENDS_PATH`` (``os.pathsep``-separated). Nothing of a refused file's
content is ever echoed.
"""

from __future__ import annotations

import copy
import errno
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ulmlpv.config.schema import Scenario
from ulmlpv.errors import ConfigError
from ulmlpv.io import NotARegularFile, open_regular

MAX_FILE_BYTES = 1_000_000
MAX_EXTENDS_DEPTH = 8
#: YAML nesting limit (after alias expansion); a scenario needs about 5 levels.
MAX_YAML_DEPTH = 64
#: Limit on the number of YAML nodes once aliases are expanded (a scenario has a few
#: hundred). Aliases of aliases grow exponentially ("billion laughs"); without this
#: limit the key-line walk and validation would never finish.
MAX_YAML_NODES = 100_000


EXTENDS_PATH_ENV = "ULMLPV_EXTENDS_PATH"
#: The scenario keys that hold file paths (resolved by the rule above).
PATH_KEYS = (("nominal", "file"), ("simulation", "files"), ("vehicle", "plant", "fmu"))


def default_config_dir() -> Path:
    """The shared ``configs/`` folder: ``$ULMLPV_CONFIG_DIR`` or the project's own."""
    env = os.environ.get("ULMLPV_CONFIG_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "configs"


@dataclass
class Source:
    """Where a value came from, for error messages."""

    file: str
    line: int | None = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}" if self.line else self.file


@dataclass
class LoadedScenario:
    """A validated scenario plus what is needed to explain and reproduce it.

    Examples
    --------
    >>> import ulmlpv
    >>> sc = ulmlpv.load("scenarios/paper.yaml", ["ulm.alpha=8"])
    >>> sc.path.name, sc.overrides, sc.scenario.ulm.alpha
    ('paper.yaml', ['ulm.alpha=8'], 8.0)
    """

    scenario: Any  # ulmlpv.config.schema.Scenario
    path: Path
    raw: dict
    overrides: list[str] = field(default_factory=list)
    sources: dict[tuple, Source] = field(default_factory=dict)
    #: The scenario file and its ``extends:`` chain, absolute, in reading order.
    files: list[Path] = field(default_factory=list)
    #: Filled by the pre-flight: {role: [(absolute path, sha256, bytes), ...]}.
    inputs: dict = field(default_factory=dict)
    #: Key path -> the override that set it, as the user typed it (``--set k=v``, ``--seed N``).
    override_labels: dict[tuple, str] = field(default_factory=dict)

    def origin(self, dotted: str) -> str | None:
        """Where a key's value came from: the override that set it (or a section around it), as
        typed, else the file and line; None when it is a built-in default.

        Parameters
        ----------
        dotted : str
            The key path, e.g. ``simulation.controller_dt``.
        """
        return _origin(tuple(dotted.split(".")), self.override_labels, self.sources)


def _origin(key: tuple, overrides: dict[tuple, str], sources: dict[tuple, Source]) -> str | None:
    """The override (its label) that set ``key``, a key inside it or a section around it; else the
    file and line of the innermost section with a source; None for a built-in default."""
    set_by = [k for k in overrides if key[: len(k)] == k or k[: len(key)] == key] if key else []
    if set_by:
        return overrides[max(set_by, key=len)]
    for n in range(len(key), 0, -1):
        if key[:n] in sources:
            return str(sources[key[:n]])
    return None


# --------------------------------------------------------------------------- YAML
def _read_text(path: Path) -> str:
    # One bounded read: a device such as /dev/zero must not be read forever, and the
    # error depends on what open() says rather than on a racy exists()/is_dir().
    try:
        with open_regular(path) as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except NotARegularFile as exc:
        what = "is a directory" if exc.errno == errno.EISDIR else f"is {exc.strerror}"
        raise ConfigError(f"{path}: {what}, expected a YAML scenario file") from None
    except FileNotFoundError:
        if path.is_symlink():
            raise ConfigError(f"{path}: no such file (a symbolic link whose target does not exist)") from None
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, expected a YAML scenario file") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ConfigError(f"{path}: cannot be read (a loop of symbolic links)") from None
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:  # an embedded NUL byte in the name
        raise ConfigError(f"{str(path)!r}: not a usable file name ({exc})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f"{path}: larger than the {MAX_FILE_BYTES}-byte limit for a scenario")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{path}:{line}: not valid UTF-8 (byte 0x{data[exc.start]:02x} "
                          f"at offset {exc.start})") from None


class _GuardedSafeLoader(yaml.SafeLoader):
    """PyYAML's safe loader with limits on nesting and on alias expansion.

    Sizes are computed bottom-up while composing, so the cost is linear in the
    text even for an alias bomb; an alias to a node still being composed (a
    recursive structure) is refused. Constructor failures outside PyYAML's own
    error classes (an integer of more than 4300 digits, a date such as
    2020-13-45) become YAML errors with the value's position.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._sizes: dict[int, tuple[int, int]] = {}  # id(node) -> (expanded nodes, expanded depth)

    def _refuse(self, problem: str, mark):
        raise yaml.composer.ComposerError(None, None, problem, mark)

    def compose_node(self, parent, index):
        event = self.peek_event()
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                self._refuse(f"nested deeper than {MAX_YAML_DEPTH} levels", event.start_mark)
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(event, yaml.AliasEvent):
            if id(node) not in self._sizes:
                self._refuse(f"alias *{event.anchor} refers to a node that contains it (recursive)", event.start_mark)
            size, depth = self._sizes[id(node)]
            if self._depth + depth > MAX_YAML_DEPTH:
                self._refuse(f"nested deeper than {MAX_YAML_DEPTH} levels once aliases are expanded", event.start_mark)
            return node
        if isinstance(node, yaml.MappingNode):
            children = [c for pair in node.value for c in pair]
        elif isinstance(node, yaml.SequenceNode):
            children = node.value
        else:
            children = []
        size = 1 + sum(self._sizes[id(c)][0] for c in children)
        depth = 1 + max((self._sizes[id(c)][1] for c in children), default=0)
        if size > MAX_YAML_NODES:
            self._refuse(
                f"more than {MAX_YAML_NODES} values once aliases are expanded (an alias bomb?)", node.start_mark
            )
        self._sizes[id(node)] = (size, depth)
        return node

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, OverflowError) as exc:
            what = f"the value {node.value[:40]!r}" if isinstance(node.value, str) else f"this {node.id}"
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {what} ({str(exc)[:200]})", node.start_mark
            ) from None


# YAML 1.1 (PyYAML) reads 1e9 and 2E-3 as strings; YAML 1.2 and every user read them as numbers.
_GuardedSafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    __import__("re").compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _yaml_error(exc: yaml.YAMLError, name: str, text: str) -> ConfigError:
    mark = getattr(exc, "problem_mark", None)
    where = f"{name}:{mark.line + 1}" if mark is not None else name
    if isinstance(exc, yaml.reader.ReaderError):  # a character offset instead of a mark
        where = f"{name}:{text[: exc.position].count(chr(10)) + 1}"
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return ConfigError(f"{where}: not valid YAML ({problem})")


_MERGE_TAG = "tag:yaml.org,2002:merge"


def parse_yaml(text: str, name: str) -> tuple[Any, dict[tuple, Source]]:
    """Parse YAML safely and return (data, {key path: Source with line}).

    Only the standard YAML tags of the safe loader are accepted; nesting and
    alias expansion are bounded (:data:`MAX_YAML_DEPTH`, :data:`MAX_YAML_NODES`);
    a key given twice in one mapping is an error (PyYAML would silently keep the
    last). The node graph is walked once, before construction (which rewrites
    merge keys in place), to record the line of every key.

    Parameters
    ----------
    text : str
        The YAML document.
    name : str
        The file name (or ``--set``) for messages and sources.
    """
    lines: dict[tuple, Source] = {}

    def record(p, line, merged):
        if merged:  # a key from a `<<: *anchor` merge: an explicit key of the same name wins
            lines.setdefault(p, Source(name, line))
        else:
            lines[p] = Source(name, line)

    def walk(n, path, merged=False):
        if isinstance(n, yaml.MappingNode):
            seen: dict[tuple, int] = {}
            for k, v in n.value:
                if isinstance(k, yaml.ScalarNode) and k.tag == _MERGE_TAG:
                    for m in v.value if isinstance(v, yaml.SequenceNode) else [v]:
                        walk(m, path, merged=True)
                    continue
                key = k.value if isinstance(k, yaml.ScalarNode) else f"<{k.id} key>"
                p = path + (key,)
                line = k.start_mark.line + 1
                if isinstance(k, yaml.ScalarNode) and not merged:
                    if (k.tag, k.value) in seen:
                        dotted = ".".join(str(x) for x in p)
                        raise ConfigError(
                            f"{name}:{line}: {dotted}: duplicate key (first given on line {seen[k.tag, k.value]})"
                        )
                    seen[k.tag, k.value] = line
                record(p, line, merged)
                walk(v, p, merged)
        elif isinstance(n, yaml.SequenceNode):
            for i, v in enumerate(n.value):
                p = path + (i,)
                record(p, v.start_mark.line + 1, merged)
                walk(v, p, merged)

    loader = None
    try:
        loader = _GuardedSafeLoader(text)  # the reader checks for unprintable characters here
        node = loader.get_single_node()
        if node is None:
            return None, lines
        walk(node, ())
        try:
            return loader.construct_document(node), lines
        except (ValueError, KeyError, AttributeError, TypeError, OverflowError):
            # PyYAML's constructors fail with plain exceptions on explicitly tagged junk
            # ("!!bool maybe", "!!timestamp nope"); find the node and report its line
            bad = _bad_scalar(node)
            if bad is None:
                raise ConfigError(f"{name}: not valid YAML (a value cannot be read)") from None
            line, tag, value = bad
            raise ConfigError(
                f"{name}:{line}: not valid YAML ({value[:40]!r} is not a valid {tag.rsplit(':', 1)[-1]})"
            ) from None
    except yaml.YAMLError as exc:
        raise _yaml_error(exc, name, text) from None
    finally:
        if loader is not None:
            loader.dispose()


def _bad_scalar(node) -> tuple[int, str, str] | None:
    """(line, tag, text) of the first scalar that the safe constructor cannot build on its own."""
    probe = yaml.SafeLoader("")
    try:
        stack = [node]
        while stack:
            n = stack.pop()
            if isinstance(n, yaml.ScalarNode):
                try:
                    probe.construct_object(n, deep=True)
                except Exception:
                    return n.start_mark.line + 1, n.tag, n.value
            elif isinstance(n, yaml.MappingNode):
                for k, v in reversed(n.value):
                    stack.extend([v, k])
            elif isinstance(n, yaml.SequenceNode):
                stack.extend(reversed(n.value))
    finally:
        probe.dispose()
    return None


def _deep_merge(base: dict, top: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _load_mapping(path: Path, depth: int, config_dir: Path, files: list[Path] | None = None,
                  allowed: list[Path] | None = None) -> tuple[dict, dict[tuple, Source]]:
    files = [] if files is None else files
    files.append(Path(os.path.abspath(path)))
    if allowed is None:
        allowed = _extends_roots(path, config_dir)
    text = _read_text(path)
    if depth > 0:  # an extends: target: report problems without echoing its content
        try:
            data, lines = parse_yaml(text, str(path))
        except ConfigError:
            raise ConfigError(f"{path}: not a scenario file (not valid YAML); it is named by an extends:") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: not a scenario file (not a mapping of scenario sections); "
                              "it is named by an extends:")
    else:
        data, lines = parse_yaml(text, str(path))
    if data is None:
        raise ConfigError(f"{path}: the file is empty; expected a mapping of scenario sections")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}:1: expected a mapping of scenario sections at the top level, found {_kind(data)}")
    for k in data:
        if not isinstance(k, str):
            raise ConfigError(f"{path}:{lines.get((k,), Source(str(path))).line}: key {k!r} must be a string")
    base_name = data.pop("extends", None)
    if base_name is None:
        return data, lines
    where = lines.get(("extends",), Source(str(path)))
    if not isinstance(base_name, str) or not base_name.strip():
        raise ConfigError(f"{where}: extends: expected a file name, found {_kind(base_name)}")
    if depth >= MAX_EXTENDS_DEPTH:
        raise ConfigError(f"{where}: extends: chain deeper than {MAX_EXTENDS_DEPTH} (a cycle?)")
    base_path = _resolve_extends(base_name, path, config_dir)
    if base_path is None:
        raise ConfigError(
            f"{where}: extends: {base_name[:80]!r} not found next to the scenario or in {config_dir}",
            hint="name a file in configs/ (for example 'default') or a path relative to the scenario",
        )
    real = Path(os.path.realpath(base_path))
    if real.suffix.lower() not in (".yaml", ".yml") or not any(_inside(real, r) for r in allowed):
        raise ConfigError(
            f"{where}: extends: {base_name[:80]!r} is outside the folders a scenario may extend from "
            f"(or not a .yaml file)",
            hint=f"allowed: the scenario's folder, {config_dir}, or a folder listed in ${EXTENDS_PATH_ENV}",
        )
    base, base_lines = _load_mapping(base_path, depth + 1, config_dir, files, allowed)
    merged_lines = dict(base_lines)
    merged_lines.update(lines)
    return _deep_merge(base, data), merged_lines


def _extends_roots(scenario_path: Path, config_dir: Path) -> list[Path]:
    """The folders ``extends:`` targets must lie in (real paths)."""
    roots = [Path(scenario_path).parent, config_dir, Path(__file__).resolve().parents[2] / "configs"]
    roots += [Path(p) for p in os.environ.get(EXTENDS_PATH_ENV, "").split(os.pathsep) if p.strip()]
    return [Path(os.path.realpath(r)) for r in roots]


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def _resolve_extends(name: str, scenario_path: Path, config_dir: Path) -> Path | None:
    candidates = []
    for stem in (name, name + ".yaml", name + ".yml"):
        candidates.append(scenario_path.parent / stem)
        candidates.append(config_dir / stem)
    for c in candidates:
        try:
            if c.is_file():
                return c
        except (OSError, ValueError):  # a name too long for the file system, for example
            continue
    return None


def _kind(v: Any) -> str:
    if v is None:
        return "nothing (null)"
    if isinstance(v, bool):
        return f"a boolean ({v})"
    if isinstance(v, (int, float)):
        r = repr(v) if not isinstance(v, int) or abs(v) < 10**40 else f"{str(v)[:12]}... ({len(str(abs(v)))} digits)"
        return f"a number ({r})"
    if isinstance(v, str):
        return f"a string ({v[:40]!r})"
    if isinstance(v, list):
        return f"a list of {len(v)} items"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


# --------------------------------------------------------------------------- overrides
def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Parse ``dotted.key=value``; the value is YAML (``alpha=5``, ``files=[a.csv]``).

    Parameters
    ----------
    text : str
        One ``--set`` argument.
    """
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected dotted.key=value")
    key, _, value = text.partition("=")
    key = key.strip()
    parts = tuple(key.split("."))
    if not key or any(not p.strip() for p in parts):
        raise ConfigError(f"--set {text!r}: the key must be a dotted path such as ulm.alpha")
    try:
        parsed = parse_yaml(value, "--set")[0] if value.strip() else None
    except ConfigError as exc:  # "--set:LINE: not valid YAML (problem)" or a duplicate key
        detail = exc.message.split(": ", 1)[-1]
        if detail.startswith("not valid YAML"):
            detail = detail[len("not valid YAML") :].strip(" ()")
        raise ConfigError(f"--set {text!r}: the value is not valid YAML ({detail})") from None
    return parts, parsed


def apply_override(data: dict, parts: tuple[str, ...], value: Any, raw: str) -> None:
    """Set ``data[parts] = value``. Unknown keys are caught by validation afterwards.

    Parameters
    ----------
    data : dict
        The merged scenario mapping (changed in place).
    parts : tuple of str
        The dotted key's parts.
    value : Any
        The parsed value.
    raw : str
        The ``--set`` argument as typed, for messages.
    """
    model: Any = Scenario
    node = data
    for i, p in enumerate(parts):
        fields = getattr(model, "model_fields", None)
        if fields is None or p not in fields:
            known = ", ".join(sorted(fields)) if fields else "none (not a section)"
            raise ConfigError(
                f"--set {raw}: unknown key '{'.'.join(parts[: i + 1])}'",
                hint=f"keys here: {known}",
            )
        if i == len(parts) - 1:
            node[p] = value
            return
        ann = fields[p].annotation
        model = ann if isinstance(ann, type) and hasattr(ann, "model_fields") else None
        current = node.get(p)
        if current is not None and not isinstance(current, dict):
            # the override must not hide what the file says there: it is still validated where it stands
            where = ".".join(parts[: i + 1])
            raise ConfigError(f"--set {raw}: '{where}' in the scenario is {type(current).__name__} "
                              f"{str(current)[:40]!r}, not a section", hint=f"fix '{where}' in the file")
        if current is None:
            node[p] = {}
        node = node[p]


# --------------------------------------------------------------------------- validation
def _override_label(raw: str, labels: dict[str, str] | None) -> str:
    """How the user wrote an override: ``--seed -1`` for the CLI's own options, else ``--set k=v``."""
    return (labels or {}).get(raw) or f"--set {raw}"


def _format_validation(exc, path: Path, sources: dict[tuple, Source], overrides: dict[tuple, str],
                       labels: dict[str, str] | None = None) -> str:
    rows = []
    labelled = {k: _override_label(raw, labels) for k, raw in overrides.items()}
    for err in exc.errors():
        loc = tuple(err["loc"])
        if not loc:
            # a check across sections names its key first ("design.input_filter_tau = ..."): point there
            head = err["msg"].removeprefix("Value error, ").split(" ", 1)[0]
            parts = tuple(head.split("."))
            if len(parts) > 1 and parts in sources or parts in overrides:
                loc = parts
            # an override the check names is what changed: blame it before the key the message starts with
            named = [k for k in overrides if len(k) > 1 and ".".join(k) in str(err["msg"])]
            if named and loc not in overrides:
                loc = named[-1]
        # pydantic adds the model name for validator errors at a model; drop non-key parts
        dotted = ".".join(str(p) for p in loc) or "(top level)"
        src = _origin(loc, labelled, sources) or str(path)
        found = err.get("input")
        kind = err["type"]
        if kind == "extra_forbidden":
            msg = "unknown key (not part of the scenario schema)"
        elif kind == "missing":
            msg = "required key is missing"
        elif kind == "value_error" and (str(err["msg"]).startswith("Value error, expected ") or not err["loc"]):
            msg = err["msg"].removeprefix("Value error, ")  # the schema's own words name what it found
        else:
            msg = err["msg"]
            if found is not None and not isinstance(found, dict):
                msg += f"; found {_kind(found)}"
        rows.append(f"{src}: {dotted}: {msg}")
    return "invalid scenario\n  " + "\n  ".join(rows)


def resolve_paths(data: dict, sources: dict[tuple, Source], override_src: dict[tuple, str],
                  cwd: str | None = None) -> None:
    """Make the path values of :data:`PATH_KEYS` absolute by the module's rule (in place).

    A value set by an override is relative to ``cwd`` (default: the working directory);
    a value from a file is relative to that file's folder. Names without a ``.csv``
    suffix in ``simulation.files`` are shipped drive cycles and stay names.

    Parameters
    ----------
    data : dict
        The merged scenario mapping (changed in place).
    sources : dict
        Key path -> the :class:`Source` (file, line) that set it.
    override_src : dict
        Key path -> the override that set it.
    cwd : str, optional
        The folder relative override paths start from.
    """
    cwd = cwd or os.getcwd()

    def base_of(key: tuple) -> str:
        if any(k[: len(key)] == key or key[: len(k)] == k for k in override_src):
            return cwd
        src = sources.get(key)
        return str(Path(src.file).parent) if src is not None else cwd

    def absolute(value, base):
        if not isinstance(value, str) or not value.strip():
            return value
        return os.path.normpath(os.path.join(base, os.path.expanduser(value)))

    nominal = data.get("nominal")
    if isinstance(nominal, dict) and isinstance(nominal.get("file"), str):
        nominal["file"] = absolute(nominal["file"], base_of(("nominal", "file")))
    plant = (data.get("vehicle") or {}).get("plant") if isinstance(data.get("vehicle"), dict) else None
    if isinstance(plant, dict) and isinstance(plant.get("fmu"), str):
        plant["fmu"] = absolute(plant["fmu"], base_of(("vehicle", "plant", "fmu")))
    sim = data.get("simulation")
    if isinstance(sim, dict) and isinstance(sim.get("files"), list):
        base = base_of(("simulation", "files"))
        sim["files"] = [absolute(f, base) if isinstance(f, str) and f.lower().endswith(".csv") else f
                        for f in sim["files"]]


def load_scenario(
    path: str | os.PathLike,
    overrides: list[str] | None = None,
    *,
    config_dir: Path | None = None,
    labels: dict[str, str] | None = None,
) -> LoadedScenario:
    """Read, merge and validate a scenario file.

    Parameters
    ----------
    path : path-like
        The scenario YAML.
    overrides : list of str
        ``dotted.key=value`` strings, applied in order after ``extends``.
    config_dir : Path, optional
        Where ``extends:`` names are looked up (default :func:`default_config_dir`).
    labels : dict of str to str, optional
        How an override was given when not as ``--set`` (``{"seed=-1": "--seed -1"}``),
        for error messages.

    Raises
    ------
    ConfigError
        For any problem, with file, line, key path, expected and found.
    """
    p = Path(path)
    files: list[Path] = []
    data, sources = _load_mapping(p, 0, config_dir or default_config_dir(), files)
    override_src: dict[tuple, str] = {}
    for raw in overrides or []:
        try:
            parts, value = parse_override(raw)
            apply_override(data, parts, value, raw)
        except ConfigError as exc:
            if labels and raw in labels:  # name the option the user typed, not its --set form
                exc.message = exc.message.replace(f"--set {raw!r}", labels[raw]).replace(f"--set {raw}", labels[raw])
            raise
        override_src[parts] = raw
    resolve_paths(data, sources, override_src)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation(exc, p, sources, override_src, labels)) from None
    return LoadedScenario(scenario=scenario, path=p, raw=data, overrides=list(overrides or []), sources=sources,
                          files=files,
                          override_labels={k: _override_label(raw, labels) for k, raw in override_src.items()})


def section(scenario, dotted: str) -> Any:
    """The JSON-able value of one section (``"ulm"``, ``"simulation.controller_dt"``).

    Parameters
    ----------
    scenario : Scenario
        The validated scenario.
    dotted : str
        A section or a dotted key (a :data:`~ulmlpv.config.schema.STAGE_SECTIONS` entry).

    Notes
    -----
    With ``synthesis.method: polytopic`` (the default) the ``synthesis`` section leaves out
    ``method`` and ``grid``: the polytopic design does not read them, and every cache key
    stays what it was before the grid method existed. Likewise ``ulm.pedal_model: none`` and
    ``ulm.alpha_auto: false`` (the defaults) are left out of the ``ulm`` section.
    """
    node: Any = scenario.model_dump(mode="json")
    syn = node["synthesis"]
    if syn["method"] == "polytopic":  # the grid options are not read: keep the keys of before they existed
        del syn["method"], syn["grid"]
    if node["ulm"].get("pedal_model") == "none":  # the default: keep the keys of before the pedal model existed
        del node["ulm"]["pedal_model"]
    if node["ulm"].get("alpha_auto") is False:  # the default: a fixed alpha, keyed as before alpha_auto existed
        del node["ulm"]["alpha_auto"]
    for part in dotted.split("."):
        node = node[part]
    return node
