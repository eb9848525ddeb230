"""Reading a case: built-in name or TOML file, ``--set`` overrides, validation."""

import tomllib
import typing
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import pydantic
import tomli_w

from pycpm.case.checks import check_case
from pycpm.case.errors import CaseError
from pycpm.case.schema import Case

# Aliases accepted as the first element of a --set path.
_LIST_ALIASES = {"probe": "probes", "wall": "walls", "region": "regions"}


@dataclass(frozen=True)
class LoadedCase:
    case: Case
    source: str  # The file it came from, or "built-in NAME"
    base_directory: Path  # Relative paths in the case (table motions) start here


def builtin_cases() -> dict[str, str]:
    """Names of the built-in cases with their one-line descriptions."""
    folder = resources.files("pycpm.cases")
    found = {}
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            data = tomllib.loads(item.read_text(encoding="utf-8"))
            found[item.name[: -len(".toml")]] = data.get("description", "")
    return found


def load_case(source: str | Path, overrides: typing.Sequence[str] = ()) -> LoadedCase:
    """Load, override and validate a case; any problem raises :class:`CaseError`."""
    text, label, base = _read_source(str(source))
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise CaseError("(file)", label, f"is not valid TOML: {error}", label) from None
    for override in overrides:
        _apply_override(data, override, label)
    return LoadedCase(validate_case(data, label, base), label, base)


def validate_case(data: dict, label: str = "", base_directory: Path = Path(".")) -> Case:
    """Validate a case given as a dictionary (what the TOML file holds)."""
    try:
        case = Case.model_validate(data)
    except pydantic.ValidationError as error:
        raise _case_error(error, label) from None
    try:
        check_case(case, base_directory)
    except CaseError as error:
        error.source = label
        raise CaseError(error.key, error.value, error.allowed, label) from None
    return case


def resolved_toml(case: Case) -> str:
    """The case with every default filled in, as TOML that loads back to the same case."""
    return tomli_w.dumps(case.model_dump(exclude_none=True))


def _read_source(source: str) -> tuple[str, str, Path]:
    path = Path(source)
    if path.suffix == ".toml" or path.is_file():  # A folder of that name (a run's output) is not a case file
        if not path.is_file():
            raise CaseError("CASE", source, f"no such case file; built-in cases: {', '.join(builtin_cases())}")
        try:
            return path.read_text(encoding="utf-8"), str(path), path.resolve().parent
        except UnicodeDecodeError as error:
            raise CaseError("(file)", str(path), f"must be UTF-8 text ({error.reason} at byte {error.start})") from None
    builtin = resources.files("pycpm.cases") / f"{source}.toml"
    if not builtin.is_file():
        raise CaseError(
            "CASE", source, f"is neither a case file nor a built-in case; built-in cases: {', '.join(builtin_cases())}"
        )
    # A built-in case's table files lie beside it in the package.
    return builtin.read_text(encoding="utf-8"), f"built-in {source}", Path(str(resources.files("pycpm.cases")))


def _apply_override(data: dict, override: str, label: str) -> None:
    """Apply ``dotted.key=value``; list entries are chosen by name or by index. The bare word ``none``
    removes the key, so that its default applies (e.g. ``numerics.surface_blend=none``)."""
    if "=" not in override:
        raise CaseError("--set", override, "must be KEY=VALUE, e.g. particle_spacing=0.005", label)
    path, raw = (part.strip() for part in override.split("=", 1))
    try:
        value = tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw  # A bare word is taken as a string
    keys = path.split(".")
    if keys and keys[0] in _LIST_ALIASES:
        keys[0] = _LIST_ALIASES[keys[0]]
    target = data
    for depth, key in enumerate(keys[:-1]):
        target = _step(target, key, ".".join(keys[: depth + 1]), label, create=True)
    last = keys[-1]
    if raw == "none":
        if not isinstance(target, dict):
            raise CaseError("--set", path, "none removes a table's key; a list entry cannot be removed", label)
        target.pop(last, None)
        return
    if isinstance(target, list):
        _step(target, last, path, label, create=False)
        target[_list_position(target, last, path, label)] = value
    elif isinstance(target, dict):
        target[last] = value
    else:
        raise CaseError("--set", path, f"'{'.'.join(keys[:-1])}' is a value, not a table", label)


def _step(container, key: str, path: str, label: str, create: bool):
    if isinstance(container, dict):
        if key not in container and create:
            container[key] = {}
        return container[key]
    if isinstance(container, list):
        return container[_list_position(container, key, path, label)]
    raise CaseError("--set", path, "goes into a value, not a table", label)


def _list_position(items: list, key: str, path: str, label: str) -> int:
    if key.isdigit() and int(key) < len(items):
        return int(key)
    for position, item in enumerate(items):
        if isinstance(item, dict) and item.get("name") == key:
            return position
    names = [str(item.get("name")) for item in items if isinstance(item, dict) and "name" in item]
    allowed = f"names: {', '.join(names)}" if names else f"indices 0..{len(items) - 1}"
    raise CaseError("--set", path, f"'{key}' matches no entry; use one of the {allowed}", label)


def _case_error(error: pydantic.ValidationError, label: str) -> CaseError:
    problems = error.errors(include_url=False)
    first = problems[0]
    loc = _clean_location(first["loc"])
    key = _format_key(loc)
    if first["type"] == "extra_forbidden":
        allowed = _allowed_keys(first["loc"][:-1])
        text = f"is not a known key; allowed here: {', '.join(allowed)}"
    elif first["type"] == "missing":
        text = "is required but missing"
    else:
        text = first["msg"][0].lower() + first["msg"][1:]
    if len(problems) > 1:
        others = ", ".join(_format_key(_clean_location(p["loc"])) for p in problems[1:4])
        more = "..." if len(problems) > 4 else ""
        text += f" (also: {others}{more})"
    value = first.get("input") if first["type"] != "missing" else None
    return CaseError(key, value, text, label)


def _clean_location(loc: tuple) -> tuple:
    """Drop the union tag that Pydantic inserts for discriminated motions."""
    if len(loc) >= 3 and loc[0] == "motions" and loc[2] in ("translation", "rotation", "table"):
        return loc[:2] + loc[3:]
    return loc


def _format_key(loc: tuple) -> str:
    key = ""
    for part in loc:
        key += f"[{part}]" if isinstance(part, int) else (f".{part}" if key else str(part))
    return key or "(top level)"


def _allowed_keys(loc: tuple) -> list[str]:
    """Field names of the model found at ``loc`` inside a case."""
    annotation = Case
    for part in loc:
        model = _model_of(annotation)
        if model is not None and isinstance(part, str) and part in model.model_fields:
            annotation = model.model_fields[part].annotation
        else:
            annotation = _item_of(annotation, part)
    model = _model_of(annotation)
    return sorted(model.model_fields) if model is not None else []


def _model_of(annotation):
    """The model an annotation stands for, looking through Optional and Annotated only."""
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        return annotation
    if typing.get_origin(annotation) in (list, dict):
        return None
    for argument in typing.get_args(annotation):
        model = _model_of(argument)
        if model is not None:
            return model
    return None


def _item_of(annotation, part):
    """The annotation of one item of a list, a dict, or (by tag) a union of motions."""
    origin = typing.get_origin(annotation)
    arguments = typing.get_args(annotation)
    if origin is typing.Annotated:
        return _item_of(arguments[0], part)
    if origin is list:
        return arguments[0]
    if origin is dict:
        return arguments[1]
    if arguments:
        for argument in arguments:
            model = _model_of(argument)
            if model is not None and "type" in model.model_fields:
                if typing.get_args(model.model_fields["type"].annotation) == (part,):
                    return model
        for argument in arguments:
            inner = _item_of(argument, part)
            if inner is not argument:
                return inner
    return annotation
