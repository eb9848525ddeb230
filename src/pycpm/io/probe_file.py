"""probes.csv: header ``time,<probe names>``, one row per probe interval, flushed as it goes."""

from pathlib import Path


class ProbeFile:
    def __init__(self, path: Path, names: list[str]):
        self.path = Path(path)
        self._stream = open(self.path, "w", encoding="utf-8", newline="")
        self._stream.write(",".join(["time", *names]) + "\n")
        self._stream.flush()

    def write(self, time: float, values: list[float]) -> None:
        self._stream.write(",".join(f"{v:.10g}" for v in [time, *values]) + "\n")
        self._stream.flush()

    def close(self) -> None:
        self._stream.close()
