"""Case files: schema, validation, loading and the particle builder."""

from pycpm.case.errors import CaseError
from pycpm.case.loader import LoadedCase, builtin_cases, load_case, resolved_toml, validate_case

__all__ = ["CaseError", "LoadedCase", "builtin_cases", "load_case", "resolved_toml", "validate_case"]
