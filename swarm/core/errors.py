"""Error types shared by every command, and the exit statuses of ``docs/contract.md``."""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_NOT_ARRIVED = 3


class InputError(ValueError):
    """Bad user input (scenario, map, option). ``str(err)`` is one clear line naming the file,
    the field and the fix; the CLI prints it and exits 2."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        field: str | None = None,
        fix: str | None = None,
    ) -> None:
        parts = []
        if file:
            parts.append(f"{file}:")
        if field:
            parts.append(f"{field}:")
        parts.append(message)
        if fix:
            parts.append(f"({fix})")
        super().__init__(" ".join(parts))
        self.message = message
        self.file = file
        self.field = field
        self.fix = fix
