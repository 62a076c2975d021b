"""The predicates: 21 action + 63 condition predicates over one step's signals (docs/method.md §2).

    terms    the declaration types (Theta, Term, Predicate), the helpers the catalogue is written
             with (ge, le, flag, no_flag, th, _p, any_of) and the error classes
    library  the catalogue itself (ACTIONS, CONDITIONS, CATALOGUE, the name tuples) and its
             lookups (get, select, manifest_entries, predicate_names); needs no torch
    layer    `PredicateLayer`: the vectorised, ONNX-exportable torch evaluation of a subset

The package re-exports the catalogue, not the layer: importing names or manifest entries
does not import torch (`features.predicates.layer` does).
"""

from __future__ import annotations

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

