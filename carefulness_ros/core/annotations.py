"""Ground-truth movements, as carried by bags (MovementAnnotation) and CSV files."""

from __future__ import annotations

from dataclasses import dataclass

KINDS = ("transport", "reach", "return", "other")
LABELS = ("C", "NC", "")


@dataclass(frozen=True)
class Annotation:
    """One annotated movement; times in ns on the camera's clock."""

    start_ns: int
    end_ns: int
    kind: str  # one of KINDS
    label: str  # C, NC or "" (no object)
    subject: str = ""
    scenario: str = ""

    @property
    def is_transport(self) -> bool:
        return self.kind == "transport"

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9
