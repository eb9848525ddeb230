"""The error a user gets for a case file that pycpm cannot run."""


class CaseError(Exception):
    """A case-file problem: names the key, the value given and what is allowed."""

    def __init__(self, key: str, value, allowed: str, source: str = ""):
        self.key = key
        self.value = value
        self.allowed = allowed
        self.source = source
        super().__init__(self.message())

    def message(self) -> str:
        where = f"case '{self.source}': " if self.source else ""
        return f"{where}key '{self.key}' = {_show(self.value)}: {self.allowed}"


def _show(value) -> str:
    if value is None:
        return "(not given)"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
