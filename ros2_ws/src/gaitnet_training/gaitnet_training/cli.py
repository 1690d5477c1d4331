"""Command lines from dataclasses: each field of an arguments dataclass is a --field-name flag.

    parser = argparse.ArgumentParser(description=__doc__)
    add_dataclass_arguments(parser, Args)
    args = Args(**vars(parser.parse_args(argv)))

A field's help is its `metadata['help']`, else the string literal written under it (a field
docstring). Its type is the annotation (`X | None` takes X; a None default stays None when the
flag is not given). A bool field defaulting to False is a plain flag; one defaulting to True
also gets --no-field-name.
"""

from __future__ import annotations

import argparse
import ast
from dataclasses import MISSING, fields, is_dataclass
import inspect
import textwrap
import types
import typing
from typing import Any


def field_docs(cls: type) -> dict[str, str]:
    """Field docstrings (the string literal under each field) of a dataclass."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for a, b in zip(body, body[1:]):
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
                and isinstance(b.value.value, str)):
            docs[a.target.id] = ' '.join(b.value.value.split())
    return docs


def _flag_type(hint: Any) -> type:
    """The argparse type of an annotation: X for `X | None`; int, float, str or bool."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            hint = args[0]
    if hint not in (int, float, str, bool):
        raise TypeError(f'no command-line type for {hint!r}')
    return hint


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """One --field-name flag per field of the dataclass `cls`, with its default."""
    if not is_dataclass(cls):
        raise TypeError(f'{cls!r} is not a dataclass')
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in fields(cls):
        flag = '--' + f.name.replace('_', '-')
        help_text = f.metadata.get('help', docs.get(f.name, ''))
        default = f.default if f.default is not MISSING else f.default_factory()
        typ = _flag_type(hints[f.name])
        if typ is bool:
            action = argparse.BooleanOptionalAction if default else 'store_true'
            parser.add_argument(flag, action=action, default=default, help=help_text)
        elif default is None:
            parser.add_argument(flag, type=typ, default=None, help=help_text)
        else:
            parser.add_argument(flag, type=typ, default=default,
                                help=f'{help_text} (default: {default})')


def parse_dataclass(cls: type, argv: list[str] | None, description: str | None) -> Any:
    """An instance of the dataclass `cls` from the command line (sys.argv[1:] when None)."""
    parser = argparse.ArgumentParser(description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_dataclass_arguments(parser, cls)
    return cls(**vars(parser.parse_args(argv)))
