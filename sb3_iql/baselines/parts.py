"""A Q-learning baseline's builder takes its parts' parameters, declared once on the parts' classes.

Each Q-learning baseline is a warm start and/or a reward shaping on :class:`~sb3_iql.IQL`
(:mod:`sb3_iql.baselines`). Its builder (:func:`~sb3_iql.baselines.dfql.dfql`, ``fiql``, ``ppql``)
takes every parameter of its parts by name or position, with their defaults and annotations, and
:func:`built_from` makes that builder from the parts' ``__init__``: so a parameter is listed, checked
and documented once, on its class, and :func:`inspect.signature` / ``help()`` still show the builder's
whole parameter list (which :func:`~sb3_iql.baselines.baseline_kwargs` reads to route its keywords).
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

#: a part's parameter that is not the builder's: a warm start's callback verbosity (IQL has its own)
NOT_BUILDER_PARAMETERS = ("verbose",)

Builder = Callable[..., dict[str, Any]]


def builder_parameters(part: type, defaults: dict[str, Any]) -> tuple[list[inspect.Parameter], str | None]:
    """``part``'s ``__init__`` parameters as a builder's, and the name of its ``**name`` if any: ``verbose``
    is dropped, ``**name`` becomes a dict argument ``name`` (default None), ``defaults`` replaces the
    defaults it names."""
    out, spread = [], None
    for p in inspect.signature(part).parameters.values():
        if p.name in NOT_BUILDER_PARAMETERS:
            continue
        if p.kind is p.VAR_KEYWORD:
            spread = p.name
            p = p.replace(kind=p.POSITIONAL_OR_KEYWORD, default=None, annotation="dict[str, Any] | None")
        out.append(p.replace(default=defaults[p.name]) if p.name in defaults else p)
    return out, spread


def make_part(part: type, names: list[str], spread: str | None, arguments: dict[str, Any]) -> Any:
    """``part`` made from the builder's bound ``arguments``: its ``names``, and the dict ``spread`` as ``**``."""
    given = {name: arguments[name] for name in names if name != spread}
    spread_given = (arguments[spread] or {}) if spread is not None else {}
    return part(**given, **spread_given)  # a name in both is a TypeError, as in ``part(x=1, **{"x": 2})``


def built_from(*parts: type, **defaults: Any) -> Callable[[Callable[..., dict[str, Any]]], Builder]:
    """Decorate ``recipe(*made_parts) -> IQL kwargs`` into the builder that takes the parts' parameters.

    The builder's parameters are those of ``parts`` in order (:func:`builder_parameters`; two parts
    may not share a name), with ``defaults`` overriding some defaults (FIQL's Euclidean distance). A
    call binds them like any function's (a wrong name or count is a ``TypeError``), makes each part
    from its own parameters and passes the parts to ``recipe``, whose name and docstring it keeps.
    """
    per_part = [(part, *builder_parameters(part, defaults)) for part in parts]
    signature = inspect.Signature([p for _, params, _ in per_part for p in params], return_annotation="dict[str, Any]")
    unknown = set(defaults) - set(signature.parameters)
    if unknown:
        raise TypeError(f"defaults {sorted(unknown)} are not parameters of {[p.__name__ for p in parts]}")
    makers = [(part, [p.name for p in params], spread) for part, params, spread in per_part]

    def decorate(recipe: Callable[..., dict[str, Any]]) -> Builder:
        @functools.wraps(recipe, assigned=("__module__", "__name__", "__qualname__", "__doc__"))
        def builder(*args: Any, **kwargs: Any) -> dict[str, Any]:
            try:
                bound = signature.bind(*args, **kwargs)
            except TypeError as error:  # as a plain function's: name the builder
                raise TypeError(f"{recipe.__name__}() {error}") from None
            bound.apply_defaults()
            return recipe(*(make_part(*made, bound.arguments) for made in makers))

        builder.__signature__ = signature  # type: ignore[attr-defined]  # what inspect and help() report
        return builder

    return decorate
