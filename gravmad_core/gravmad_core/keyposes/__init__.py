"""Keypose discovery and sub-goal keypose discovery (paper Section 3.2, Appendix A.2)."""

from .discovery import discover_keyposes, may_become_keypose

__all__ = ["discover_keyposes", "may_become_keypose"]
