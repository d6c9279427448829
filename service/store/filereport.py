"""The report of storing one feedback file (preference answers or corrections)."""

from __future__ import annotations

from dataclasses import dataclass, field

from robots.issues import Issue


@dataclass
class FileReport:
    """What storing one file of answers or corrections did: all of it or none (`dry_run`:
    checked only)."""

    file: str
    records: int = 0
    valid: int = 0
    invalid: list[Issue] = field(default_factory=list)
    stored: int = 0
    duplicates: int = 0
    parts_added: list[str] = field(default_factory=list)
    dry_run: bool = False
    seconds: float = 0.0

    def to_json(self) -> dict[str, object]:
        return {
            "file": self.file,
            "dry_run": self.dry_run,
            "records": self.records,
            "valid": self.valid,
            "stored": self.stored,
            "duplicates": self.duplicates,
            "parts_added": self.parts_added,
            "errors": [str(i) for i in self.invalid],
            "seconds": round(self.seconds, 3),
        }
