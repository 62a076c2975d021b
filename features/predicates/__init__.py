"""The predicates: 20 action + 63 condition predicates over one step's signals (docs/method.md §2).

    terms    the declaration types (Theta, Term, Predicate), the helpers the catalogue is written
             with (ge, le, flag, no_flag, th, _p, any_of) and the error classes
    library  the catalogue itself (ACTIONS, CONDITIONS, CATALOGUE, the name tuples) and its
             lookups (get, select, manifest_entries, predicate_names); needs no torch
    layer    `PredicateLayer`: the vectorised, ONNX-exportable torch evaluation of a subset

`PredicateLayer` is loaded on first use (module ``__getattr__``), so that importing the
catalogue through this package does not import torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from features.predicates.library import (
    ACT,
    ACTION_NAMES,
    ACTIONS,
    CATALOGUE,
    COND,
    CONDITION_NAMES,
    CONDITIONS,
    NAMES,
    get,
    manifest_entries,
    predicate_names,
    select,
)
from features.predicates.terms import (
    CATEGORIES,
    KINDS,
    Predicate,
    PredicateDefinitionError,
    Term,
    Theta,
    UnknownPredicateError,
    ge,
    th,
)
from features.predicates.terms import _p as _p

if TYPE_CHECKING:
    from features.predicates.layer import PredicateLayer

__all__ = [
    "ACT",
    "ACTIONS",
    "ACTION_NAMES",
    "CATALOGUE",
    "CATEGORIES",
    "COND",
    "CONDITIONS",
    "CONDITION_NAMES",
    "KINDS",
    "NAMES",
    "Predicate",
    "PredicateDefinitionError",
    "PredicateLayer",
    "Term",
    "Theta",
    "UnknownPredicateError",
    "ge",
    "get",
    "manifest_entries",
    "predicate_names",
    "select",
    "th",
]


def __getattr__(name: str) -> Any:
    if name == "PredicateLayer":
        from features.predicates.layer import PredicateLayer

        return PredicateLayer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
