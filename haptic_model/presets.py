"""Presets: TOML files that describe a run. They are data, parsed and checked, never executed.

A preset has a top-level ``name`` and ``description`` and one table per section of
:class:`~haptic_model.config.LabConfig` (``device``, ``surface``, ``object``, ``tbg``,
``controller``, ``trajectory``, ``sim``, ``guided`` with its ``guided.local_object``). Keys are
named as in the paper (``t_b``, ``alpha0``, ``delta``, ``K_d``, ...); a missing key takes its
default. Loading checks names (an unknown key is an error suggesting the closest valid one),
types and ranges, and that the desired path stays inside the device's workspace.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import sys
import typing
from pathlib import Path

import tomlkit

from .config import GuidedParams, LabConfig, TimedChange
from .resources import presets_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SECTIONS = (
    "device",
    "surface",
    "object",
    "tbg",
    "controller",
    "trajectory",
    "sim",
    "guided",
    "sensors",
)
TOP_KEYS = ("name", "description")
CHANGES = "changes"  # the [[changes]] array of tables (timed parameter changes)


class PresetError(ValueError):
    """A preset that cannot be used: the message names the key, the value and what is allowed."""


# ----------------------------------------------------------------------------- reading


def preset_names() -> list[str]:
    """Names of the bundled presets (files in presets/)."""
    return sorted(p.stem for p in presets_dir().glob("*.toml"))


def list_presets() -> list[tuple[str, str]]:
    """(name, one-line description) of every bundled preset."""
    out = []
    for name in preset_names():
        try:
            data = tomllib.loads((presets_dir() / f"{name}.toml").read_text())
            out.append(
                (
                    name,
                    str(data.get("description", "")).strip().splitlines()[0]
                    if data.get("description")
                    else "",
                )
            )
        except (OSError, tomllib.TOMLDecodeError) as exc:
            out.append((name, f"(unreadable: {exc})"))
    return out


def resolve_preset_path(name_or_path: str | Path) -> Path:
    """A bundled preset's file from its name, or the given path; clear error otherwise."""
    s = str(name_or_path)
    p = Path(s)
    if p.suffix == ".toml" or p.exists() or "/" in s or "\\" in s or s in (".", ".."):
        if p.is_dir():
            raise PresetError(
                f"preset {s!r} is a folder, not a preset file: give a .toml "
                f"file or a bundled name ({', '.join(preset_names())})"
            )
        if p.exists() and not p.is_file():
            from .files import _describe

            raise PresetError(
                f"preset {s!r} is {_describe(p)}, not a preset file: give a "
                f".toml file or a bundled name ({', '.join(preset_names())})"
            )
        if not p.is_file():
            raise PresetError(f"preset file {s!r} does not exist")
        return p
    cand = presets_dir() / f"{s}.toml"
    if cand.is_file():
        return cand
    names = preset_names()
    close = difflib.get_close_matches(s, names, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise PresetError(f"unknown preset {s!r}: the bundled presets are {names}.{hint}")


def bundled_preset(name: str) -> Path:
    """The file of the bundled preset ``name``, for a value that comes from outside (the lab's
    preset dropdown): only an exact bundled name is accepted; the name is never used as a
    path. Raises PresetError otherwise."""
    names = preset_names()
    if not isinstance(name, str) or name not in names:
        raise PresetError(
            f"preset {name!r} is not one of the bundled presets: choose one of {names}"
        )
    return presets_dir() / f"{name}.toml"


#: largest preset read, file or upload [bytes] (the bundled ones are ~3 kB; 2 MiB holds a
#: waypoints table of ~50,000 rows)
MAX_PRESET_BYTES = 2 * 1024 * 1024
#: deepest nesting of arrays / inline tables in a preset (a waypoints table needs 2); a
#: deeper one is refused before parsing (the TOML parser recurses once per level)
MAX_NESTING = 16


def _nesting_depth(text: str) -> tuple[int, int]:
    """(deepest nesting of [ and { inside values, its line) of TOML text, ignoring strings,
    comments and table headers ([section], [[array]])."""
    depth = best = 0
    best_line = line = 1
    i, n = 0, len(text)
    at_line_start = True
    while i < n:
        ch = text[i]
        if ch == "\n":
            line += 1
            at_line_start = True
            i += 1
            continue
        if ch in " \t\r":
            i += 1
            continue
        if ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if ch in "\"'":
            if text.startswith(ch * 3, i):
                end = text.find(ch * 3, i + 3)
                while end >= 0 and ch == '"' and _escaped(text, end):
                    end = text.find(ch * 3, end + 1)
                line += text.count("\n", i, n if end < 0 else end)
                i = n if end < 0 else end + 3
            else:
                j = i + 1
                while j < n and text[j] != ch and text[j] != "\n":
                    j += 2 if (ch == '"' and text[j] == "\\") else 1
                i = j + 1
            at_line_start = False
            continue
        if at_line_start and depth == 0 and ch == "[":  # a table header: skip the line
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        at_line_start = False
        if ch in "[{":
            depth += 1
            if depth > best:
                best, best_line = depth, line
        elif ch in "]}":
            depth = max(0, depth - 1)
        i += 1
    return best, best_line


def _escaped(text: str, pos: int) -> bool:
    k, back = pos - 1, 0
    while k >= 0 and text[k] == "\\":
        back += 1
        k -= 1
    return back % 2 == 1


def _parse_toml(text: str, where: str) -> dict:
    """tomllib.loads with the nesting cap and one-line errors (``where`` names the source)."""
    depth, line = _nesting_depth(text)
    if depth > MAX_NESTING:
        raise PresetError(
            f"{where} nests arrays or inline tables {depth} deep (line {line}): "
            f"at most {MAX_NESTING} levels are allowed (a waypoints table "
            "needs 2)"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PresetError(f"{where} is not valid TOML: {exc}") from None
    except RecursionError:
        raise PresetError(
            f"{where} nests too deep to parse: at most {MAX_NESTING} levels are allowed"
        ) from None


def _decode(data: bytes, where: str) -> str:
    if len(data) > MAX_PRESET_BYTES:
        raise PresetError(
            f"{where} is {len(data):,} bytes: at most {MAX_PRESET_BYTES:,} bytes "
            "(MAX_PRESET_BYTES) are allowed for a preset"
        )
    if b"\x00" in data:
        raise PresetError(f"{where} is a binary file, not a TOML preset (it holds NUL bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PresetError(
            f"{where} is not a UTF-8 text file (byte 0x{data[exc.start]:02x} at "
            f"offset {exc.start}): a preset is TOML text"
        ) from None


def _read_preset_file(path: Path) -> str:
    where = f"preset {str(path)!r}"
    try:
        size = path.stat().st_size
        if size > MAX_PRESET_BYTES:
            raise PresetError(
                f"{where} is {size:,} bytes: at most {MAX_PRESET_BYTES:,} bytes "
                "(MAX_PRESET_BYTES) are allowed for a preset"
            )
        with open(path, "rb") as fh:
            data = fh.read(MAX_PRESET_BYTES + 1)
    except OSError as exc:
        raise PresetError(f"{where} cannot be read: {exc.strerror or exc}") from None
    return _decode(data, where)


def load_preset(name_or_path: str | Path, overrides: list[str] | None = None) -> LabConfig:
    """Load a bundled preset by name (``"paper"``) or a TOML file by path, then apply
    ``overrides`` (``["tbg.t_b=0.5", ...]``) and check everything."""
    path = resolve_preset_path(name_or_path)
    data = _parse_toml(_read_preset_file(path), f"preset {str(path)!r}")
    cfg = config_from_dict(data, base_dir=path.parent)
    if overrides:
        cfg = apply_overrides(cfg, overrides)
    return cfg


def loads_preset(
    text: str,
    base_dir: str | Path | None = None,
    *,
    untrusted: bool = False,
    mesh_dir: str | Path | None = None,
) -> LabConfig:
    """Parse preset TOML text (what a browser upload or a saved run holds).

    With ``untrusted`` (an upload), the text is limited to :data:`MAX_PRESET_BYTES` and
    ``surface.mesh_path`` / ``trajectory.replay`` may only be bare file names: a bundled mesh
    (in assets/ or assets/meshes/) or a file inside ``mesh_dir`` (the lab's own folder for
    files uploaded with the preset). Absolute paths, ``~``, ``..`` and any other name are
    refused before any file is opened, with one message whether or not the file exists (see
    :func:`check_untrusted_paths`); ``base_dir`` is then ignored.
    """
    where = "uploaded preset" if untrusted else "preset"
    if untrusted:
        size = len(text.encode("utf-8", "replace"))
        if size > MAX_PRESET_BYTES:
            raise PresetError(
                f"{where} is {size:,} bytes: at most {MAX_PRESET_BYTES:,} bytes "
                "(MAX_PRESET_BYTES) are allowed for a preset"
            )
    data = _parse_toml(text, where)
    if untrusted:
        data = check_untrusted_paths(data, mesh_dir)
        base_dir = None
    return config_from_dict(data, base_dir=base_dir)


def load_uploaded_preset(data: bytes, mesh_dir: str | Path | None = None) -> LabConfig:
    """A preset uploaded through the browser: at most :data:`MAX_PRESET_BYTES` bytes (checked
    before decoding), UTF-8 TOML, parsed with ``untrusted=True`` (see :func:`loads_preset`)."""
    if not isinstance(data, (bytes, bytearray)):
        raise PresetError(f"uploaded preset must be bytes, got {type(data).__name__}")
    return loads_preset(_decode(bytes(data), "uploaded preset"), untrusted=True, mesh_dir=mesh_dir)


#: mesh file types an uploaded preset may name (what trimesh loads as a triangle mesh)
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")


def bundled_mesh_names() -> list[str]:
    """File names of the bundled meshes (assets/ and assets/meshes/) an upload may name."""
    from .resources import assets_dir

    try:
        base = assets_dir()
    except FileNotFoundError:
        return []
    out: set[str] = set()
    for folder in (base, base / "meshes"):
        if folder.is_dir():
            out.update(
                p.name
                for p in folder.iterdir()
                if p.is_file() and p.suffix.lower() in MESH_SUFFIXES
            )
    return sorted(out)


def _plain_name(value) -> bool:
    """A bare file name: no folder part, no ~, no .., no drive, nothing hidden."""
    return (
        isinstance(value, str)
        and value != ""
        and value == value.strip()
        and "/" not in value
        and "\\" not in value
        and ":" not in value
        and "\x00" not in value
        and not value.startswith(("~", "."))
    )


def check_untrusted_paths(data: dict, mesh_dir: str | Path | None) -> dict:
    """The parsed upload with ``surface.mesh_path`` and ``trajectory.replay`` checked and
    replaced by the absolute path of the file they name (a copy; see :func:`loads_preset`).

    Only names are compared, against listings of the bundled mesh folders and of
    ``mesh_dir``: no file is opened or looked up by the uploaded string, and the message is
    the same whatever the reason (a missing file and a forbidden one cannot be told apart).
    """
    data = copy.deepcopy(data)
    md = Path(mesh_dir).resolve() if mesh_dir else None
    uploaded = sorted(p.name for p in md.iterdir() if p.is_file()) if md and md.is_dir() else []

    def allowed(section: str, key: str, bundled: list[str]) -> None:
        table = data.get(section)
        if not isinstance(table, dict) or key not in table or table[key] == "":
            return
        value = table[key]
        if key == "replay":
            msg = (
                f"{section}.{key} = {value!r} is not allowed in an uploaded preset: it must "
                "be the bare file name of a CSV uploaded with the preset"
            )
        else:
            msg = (
                f"{section}.{key} = {value!r} is not allowed in an uploaded preset: it must "
                f"be the bare file name of a bundled mesh ({', '.join(bundled) or 'none'}) "
                "or of a mesh uploaded with the preset"
            )
        if not _plain_name(value):
            raise PresetError(msg)
        if md is not None and value in uploaded:
            cand = (md / value).resolve()
            if cand.parent == md:  # a symlink out of mesh_dir is not inside it
                table[key] = str(cand)
                return
        if value in bundled:
            from .resources import assets_dir

            for folder in (assets_dir(), assets_dir() / "meshes"):
                if (folder / value).is_file():
                    table[key] = str((folder / value).resolve())
                    return
        raise PresetError(msg)

    allowed("surface", "mesh_path", bundled_mesh_names())
    allowed("trajectory", "replay", [])
    return data


def _suggest(key: str, valid) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    return f" Did you mean {close[0]!r}?" if close else f" Valid keys: {sorted(valid)}."


def _coerce(where: str, ftype, value):
    """Check and convert one TOML value to the dataclass field's type."""
    origin = typing.get_origin(ftype)
    if ftype is bool:
        if not isinstance(value, bool):
            raise PresetError(f"{where} = {value!r} is not allowed: it must be true or false")
        return value
    if ftype is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PresetError(f"{where} = {value!r} is not allowed: it must be an integer")
        return value
    if ftype is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PresetError(f"{where} = {value!r} is not allowed: it must be a number")
        return float(value)
    if ftype is str:
        if not isinstance(value, str):
            raise PresetError(f"{where} = {value!r} is not allowed: it must be a string")
        return value
    if origin is tuple:
        args = typing.get_args(ftype)
        if (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and where.endswith("K_d")
        ):
            value = [value] * len(args)
        if not isinstance(value, list) or len(value) != len(args):
            raise PresetError(
                f"{where} = {value!r} is not allowed: it must be a list of {len(args)} numbers"
            )
        return tuple(_coerce(f"{where}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if origin is list or ftype is list:
        if not isinstance(value, list):
            raise PresetError(f"{where} = {value!r} is not allowed: it must be a list")
        return value
    return value


def _build(cls, table: dict, where: str):
    if not isinstance(table, dict):
        raise PresetError(f"[{where}] must be a table, got {table!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in table.items():
        if key not in fields:
            raise PresetError(f"unknown key {where}.{key}.{_suggest(key, fields)}")
        ftype = hints[key]
        if dataclasses.is_dataclass(ftype):
            kwargs[key] = _build(ftype, value, f"{where}.{key}")
        else:
            kwargs[key] = _coerce(f"{where}.{key}", ftype, value)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise PresetError(f"[{where}] {exc}") from None


def config_from_dict(data: dict, base_dir: str | Path | None = None) -> LabConfig:
    """A checked LabConfig from a parsed preset."""
    hints = typing.get_type_hints(LabConfig)
    kwargs: dict[str, typing.Any] = {}
    for key, value in data.items():
        if key in TOP_KEYS:
            if not isinstance(value, str):
                raise PresetError(f"{key} = {value!r} is not allowed: it must be a string")
            kwargs[key] = value
        elif key in SECTIONS:
            kwargs[key] = _build(hints[key], value, key)
        elif key == CHANGES:
            if not isinstance(value, list):
                raise PresetError(
                    f"changes = {value!r} is not allowed: it must be an array of "
                    "tables [[changes]] with step, set and rearm"
                )
            kwargs[key] = [_build(TimedChange, v, f"changes[{i}]") for i, v in enumerate(value)]
        else:
            raise PresetError(
                f"unknown section or key {key!r}.{_suggest(key, SECTIONS + TOP_KEYS + (CHANGES,))}"
            )
    cfg = LabConfig(**kwargs)
    cfg.base_dir = str(base_dir) if base_dir else ""
    check_config(cfg)
    check_changes(cfg)
    return cfg


def check_changes(cfg: LabConfig) -> None:
    """Timed changes must come in step order and each must apply to the configuration in
    force at its step (every value checked as a slider change would be)."""
    base = without_changes(cfg)
    last = 0
    for i, ch in enumerate(cfg.changes):
        if ch.step < last:
            raise PresetError(
                f"changes[{i}].step = {ch.step} is not allowed: steps must not "
                f"decrease (the previous change is at step {last})"
            )
        last = ch.step
        if ch.set:
            try:
                base = apply_overrides(base, list(ch.set.items()))
            except PresetError as exc:
                raise PresetError(f"changes[{i}] (step {ch.step}): {exc}") from None


def without_changes(cfg: LabConfig) -> LabConfig:
    """``cfg`` with no timed changes (the settings in force at t = 0)."""
    return dataclasses.replace(cfg, changes=[]) if cfg.changes else cfg


def input_files(cfg: LabConfig, preset_file: str | Path | None = None) -> list[tuple[str, Path]]:
    """The files a run of ``cfg`` reads, as (what, path): the preset file, the mesh of a mesh
    surface and the CSV of a replay trajectory (those that exist). A command checks that none
    of its outputs is one of them (:func:`haptic_model.files.check_outputs`)."""
    out: list[tuple[str, Path]] = []
    if preset_file:
        out.append(("preset", Path(preset_file)))
    base = cfg.resolved_base()
    if cfg.surface.kind == "mesh" and cfg.surface.mesh_path:
        from .surfaces import _resolve_mesh_path

        p = Path(cfg.surface.mesh_path)
        if base is not None and not p.is_absolute() and (base / p).exists():
            p = base / p
        try:
            out.append(("surface.mesh_path", _resolve_mesh_path(str(p))))
        except ValueError:
            pass
    if cfg.trajectory.kind == "replay" and cfg.trajectory.replay:
        p = Path(cfg.trajectory.replay)
        if base is not None and not p.is_absolute() and not p.exists():
            p = base / p
        out.append(("trajectory.replay", p))
    return out


def _in_section(section: str, exc: Exception) -> str:
    msg = str(exc)
    return msg if msg.startswith("[") else f"[{section}] {msg}"


#: a sinusoid of the desired path or force must span at least this many control steps
MIN_STEPS_PER_PERIOD = 10


def check_rates(cfg: LabConfig) -> None:
    """The trajectory's rates against the control period: each of omega, omega2, omega3 at
    most 2 pi / (MIN_STEPS_PER_PERIOD dt), so a period spans at least 10 control steps
    (a faster sinusoid is sampled too coarsely by the zero-order hold, or aliases)."""
    dt = cfg.sim.dt
    top = 2.0 * math.pi / (MIN_STEPS_PER_PERIOD * dt)
    for name in ("omega", "omega2", "omega3"):
        v = getattr(cfg.trajectory, name)
        if abs(v) > top:
            raise ValueError(
                f"[trajectory] {name} = {v!r} rad/s is not allowed with sim.dt = {dt!r} s: a "
                f"period must span at least {MIN_STEPS_PER_PERIOD} control steps, so "
                f"|{name}| <= 2 pi / ({MIN_STEPS_PER_PERIOD} dt) = {top:.4g} rad/s"
            )


def check_config(cfg: LabConfig) -> None:
    """Cross-section checks: the surface builds, the trajectory packs and its rates suit the
    control period, and the path stays in the workspace. Messages name the section. (A
    compliant object needs no check against the control period: the engine sub-steps it at
    any period, :func:`haptic_model.contact.compliant_substeps`.)"""
    from .workspace import validate_workspace

    try:
        cfg.surface.build(cfg.resolved_base())
    except ValueError as exc:
        raise PresetError(_in_section("surface", exc)) from None
    try:
        cfg.trajectory.pack(cfg.resolved_base())
        check_rates(cfg)
    except ValueError as exc:
        raise PresetError(_in_section("trajectory", exc)) from None
    try:
        validate_workspace(cfg)
    except ValueError as exc:
        raise PresetError(str(exc)) from None


def parse_assignment(text: str) -> tuple[str, object]:
    """``"tbg.t_b=0.5"`` -> ("tbg.t_b", 0.5); the value is read as TOML (strings may be bare)."""
    if "=" not in text:
        raise PresetError(f"--set {text!r}: expected section.key=value, e.g. tbg.t_b=0.5")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_overrides(cfg: LabConfig, assignments) -> LabConfig:
    """A new, checked LabConfig with ``section.key=value`` assignments applied."""
    data = config_to_dict(cfg)
    for a in assignments:
        key, value = parse_assignment(a) if isinstance(a, str) else a
        parts = key.split(".")
        if parts[0] not in SECTIONS and parts[0] not in TOP_KEYS:
            raise PresetError(
                f"unknown section {parts[0]!r} in {key!r}.{_suggest(parts[0], SECTIONS)}"
            )
        node = data
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                raise PresetError(f"unknown key {key!r}: {p!r} is not a table")
            node = node[p]
        node[parts[-1]] = value
    return config_from_dict(data, base_dir=cfg.base_dir or None)


# ----------------------------------------------------------------------------- writing


def _plain(v):
    if dataclasses.is_dataclass(v):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def config_to_dict(cfg: LabConfig) -> dict:
    """The LabConfig as plain TOML-ready data (every value, defaults included)."""
    out: dict[str, typing.Any] = {"name": cfg.name, "description": cfg.description}
    for s in SECTIONS:
        out[s] = _plain(getattr(cfg, s))
    if cfg.changes:
        out[CHANGES] = [_plain(c) for c in cfg.changes]
    return copy.deepcopy(out)


_ATTR = re.compile(r"^\s{8}(\w+): (.*)$")


def field_docs(cls) -> dict[str, str]:
    """Attribute descriptions (with their [units]) from a dataclass docstring."""
    docs, current = {}, None
    for line in (cls.__doc__ or "").splitlines():
        m = _ATTR.match(line)
        if m:
            current = m.group(1)
            docs[current] = m.group(2).strip()
        elif current and line.startswith(" " * 12):
            docs[current] += " " + line.strip()
        else:
            current = None
    return docs


def _table(obj) -> tomlkit.items.Table:
    tbl = tomlkit.table()
    docs = field_docs(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            continue
        v = _plain(v)
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{f.name} = {v!r} cannot be written to a preset")
        item = tomlkit.item(v)
        if f.name in docs:
            item.comment(docs[f.name])
        tbl.add(f.name, item)
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            tbl.add(f.name, _table(v))
    return tbl


def dumps_preset(cfg: LabConfig) -> str:
    """The complete preset TOML of cfg, each value with its unit in a comment."""
    doc = tomlkit.document()
    doc.add(tomlkit.comment("haptic-lab preset (data only: it is parsed, never executed)"))
    doc.add("name", cfg.name)
    doc.add("description", cfg.description)
    for s in SECTIONS:
        doc.add(tomlkit.nl())
        doc.add(s, _table(getattr(cfg, s)))
    if cfg.changes:
        doc.add(tomlkit.nl())
        doc.add(
            tomlkit.comment(
                "timed parameter changes of the live run: each takes effect "
                "before control step `step` (t = step * sim.dt)"
            )
        )
        aot = tomlkit.aot()
        for ch in cfg.changes:
            t = tomlkit.table()
            t.add("step", ch.step)
            inline = tomlkit.inline_table()
            for k, v in ch.set.items():
                inline.add(k, _plain(v))
            t.add("set", inline)
            t.add("rearm", ch.rearm)
            aot.append(t)
        doc.add(CHANGES, aot)
    return tomlkit.dumps(doc)


__all__ = [
    "PresetError",
    "load_preset",
    "loads_preset",
    "load_uploaded_preset",
    "bundled_preset",
    "bundled_mesh_names",
    "check_untrusted_paths",
    "MAX_PRESET_BYTES",
    "MAX_NESTING",
    "dumps_preset",
    "list_presets",
    "preset_names",
    "apply_overrides",
    "config_to_dict",
    "config_from_dict",
    "GuidedParams",
]
