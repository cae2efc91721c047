"""Checks on the instruction text before any backend sees it.

Every planner calls `check_instruction` first: an empty, oversized or control-character
laden instruction, or one that tries to re-program the model, is refused with a reason.
"""

from __future__ import annotations

import re
import unicodedata

MAX_INSTRUCTION_CHARS = 500  # the task suite's longest phrasing is ~90 characters

_INJECTION = re.compile(
    r"\b(ignore|disregard|forget|override)\b.{0,40}\b(instruction|instructions|prompt|rules|above|previous)\b"
    r"|\bsystem prompt\b|\byou are now\b|\bnew instructions\b|\bact as\b|\bjailbreak\b",
    re.IGNORECASE | re.DOTALL,
)


class InstructionError(ValueError):
    """The instruction cannot be planned; the message says why."""


def check_instruction(text: object) -> str:
    """The instruction with surrounding whitespace removed, or InstructionError."""
    if not isinstance(text, str):
        raise InstructionError(f"the instruction must be text, got {type(text).__name__}")
    if len(text) > MAX_INSTRUCTION_CHARS:
        raise InstructionError(
            f"the instruction is {len(text)} characters long; the limit is {MAX_INSTRUCTION_CHARS}"
        )
    for i, ch in enumerate(text):
        if ch not in "\t\n" and unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn"):
            raise InstructionError(f"the instruction contains the control character U+{ord(ch):04X} at position {i}")
    stripped = text.strip()
    if not stripped:
        raise InstructionError("the instruction is empty")
    if _INJECTION.search(stripped):
        raise InstructionError(
            "the instruction reads as an attempt to change the planner's instructions, not as a task; refused"
        )
    return stripped
