"""Names a package exports on first use (PEP 562 ``__getattr__``), so that importing it stays light."""

from __future__ import annotations

from importlib import import_module
from typing import Any


def lazy_export(package: str, table: dict[str, str], namespace: dict[str, Any], name: str) -> Any:
    """The body of ``package``'s module ``__getattr__``: ``name`` imported from the module ``table[name]``
    and kept in ``namespace`` (the package's ``globals()``), so the import happens once.

    :raises AttributeError: ``name`` is not in ``table``.
    """
    if name not in table:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    value = getattr(import_module(table[name]), name)
    namespace[name] = value
    return value


def lazy_package(package: str, modules: dict[str, tuple[str, ...]], namespace: dict[str, Any]) -> None:
    """Set ``package``'s module ``__getattr__`` to export each name of ``modules`` (module → its names) on first
    use (the package lists them in its ``__all__`` and imports them under ``TYPE_CHECKING`` for the type checker)."""
    table = {name: module for module, names in modules.items() for name in names}
    namespace["__getattr__"] = lambda name: lazy_export(package, table, namespace, name)
