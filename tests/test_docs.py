"""Every case-file key of the schema is documented in docs/case-file.md."""

import typing
from pathlib import Path

import pydantic

from pycpm.case.schema import Case

REFERENCE = Path(__file__).parent.parent / "docs" / "case-file.md"


def _keys(model, prefix=""):
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        yield key
        for inner, inner_prefix in _nested(field.annotation, key):
            yield from _keys(inner, inner_prefix)


def _nested(annotation, key):
    origin, arguments = typing.get_origin(annotation), typing.get_args(annotation)
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        return [(annotation, f"{key}.")]
    if origin is dict:
        return [(m, f"{key}.NAME.") for m, _ in _nested(arguments[1], key)]
    found = []
    for argument in arguments:
        found += _nested(argument, key)
    return found


def test_every_schema_key_is_documented():
    text = REFERENCE.read_text()
    missing = sorted({k for k in _keys(Case) if f"`{k}`" not in text})
    assert not missing, f"undocumented case-file keys: {missing}"
