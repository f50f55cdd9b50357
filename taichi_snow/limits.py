"""Bounds on what a scene or a flag may ask for, checked before anything is allocated."""
import os


def available_bytes() -> int:
    """Physical memory of this machine in bytes (os.sysconf; 0 where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0
