"""Ground-truth movements, as carried by bags (MovementAnnotation) and CSV files."""

from __future__ import annotations

from dataclasses import dataclass

# Positions are the MovementAnnotation constants: KIND_TRANSPORT=0 ... KIND_OTHER=3, LABEL_NONE=0,
# LABEL_CAREFUL=1, LABEL_NOT_CAREFUL=2 (msg_schemas/msg/MovementAnnotation.msg).
KINDS = ("transport", "reach", "return", "other")
LABELS = ("", "C", "NC")


def kind_code(kind: str) -> int:
    return KINDS.index(kind) if kind in KINDS else KINDS.index("other")


def kind_name(code: int) -> str:
    return KINDS[code] if 0 <= code < len(KINDS) else "other"


def label_code(label: str) -> int:
    return LABELS.index(label) if label in LABELS else 0


def label_name(code: int) -> str:
    return LABELS[code] if 0 <= code < len(LABELS) else ""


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
