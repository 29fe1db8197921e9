"""Validation of the ``role`` argument shared by the domain builders."""

ROLES = ("student", "teacher")


def check_role(role: str) -> str:
    """Return ``role`` if it is ``"student"`` or ``"teacher"``, else raise."""
    if not isinstance(role, str):
        raise TypeError(f"role must be a str ('student' or 'teacher'), got {type(role).__name__}")
    if role not in ROLES:
        raise ValueError(f"role must be 'student' or 'teacher', got {role!r}")
    return role
