"""A command's configuration dataclass is its command line: one declaration, not two.

    >>> p = parser(CollectConfig, prog="collect", description="...")
    >>> cfg = build(CollectConfig, p.parse_args(argv))

Every field becomes ``--field-name`` (a nested dataclass field ``coacd`` gives
``--coacd-threshold`` and so on), typed from its annotation, required when it has no default,
with the field's docstring (the string under it) as its help. ``bool`` fields are flags
(``--x`` / ``--no-x`` where the default is not False); ``tuple`` fields take several values;
field metadata ``positional=True`` makes a positional argument and ``comma=True`` lets a tuple
be given as one comma-separated word.

Written here rather than taken from a library (tyro, simple-parsing): the commands keep the
flags users already type, and the whole mechanism is this page.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import types
import typing


def field_docs(cls) -> dict[str, str]:
    """Field name -> the docstring written under it in the class body (first paragraph)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and \
                isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            docs[node.target.id] = " ".join(inspect.cleandoc(nxt.value.value).split("\n\n")[0].split())
    return docs


def _unwrap(tp) -> tuple[type, bool]:
    """(the type without None, whether None is allowed)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


def _add(p: argparse.ArgumentParser, f: dataclasses.Field, tp, dest: str, flag: str, doc: str) -> None:
    tp, _ = _unwrap(tp)
    has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    default = f.default if f.default is not dataclasses.MISSING else (
        f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
    shown = has_default and default is not None and default is not False and default != ()
    if isinstance(default, tuple):
        default_text = ("," if f.metadata.get("comma") else " ").join(map(str, default))
    else:
        default_text = str(default)
    helptext = doc + (f" (default: {default_text})" if shown else "")
    helptext = helptext.replace("%", "%%")
    kw: dict = {"dest": dest, "help": helptext}
    if tp is bool:
        kw["action"] = "store_true" if default is False else argparse.BooleanOptionalAction
    elif typing.get_origin(tp) is tuple:
        item = typing.get_args(tp)[0]
        kw["type"], kw["nargs"] = item, ("+" if not has_default else "*")
    else:
        kw["type"] = tp
    if f.metadata.get("positional"):
        kw.pop("dest")
        p.add_argument(dest, **kw)
        return
    if not has_default:
        kw["required"] = True
    if "action" not in kw or kw["action"] != "store_true":
        kw.setdefault("default", default)
    p.add_argument(flag, **kw)


def add_fields(p: argparse.ArgumentParser, cls, prefix: str = "") -> None:
    """Add an argument for every field of the dataclass ``cls`` to ``p``."""
    hints, docs = typing.get_type_hints(cls), field_docs(cls)
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        if dataclasses.is_dataclass(hints[f.name]):
            add_fields(p, hints[f.name], prefix=f"{name}_")
            continue
        _add(p, f, hints[f.name], name, "--" + name.replace("_", "-"), docs.get(f.name, ""))


def parser(cls, prog: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=description)
    add_fields(p, cls)
    return p


def build(cls, args: argparse.Namespace, prefix: str = ""):
    """The ``cls`` instance from parsed ``args`` (the dataclass validates itself)."""
    hints, values = typing.get_type_hints(cls), {}
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        if dataclasses.is_dataclass(hints[f.name]):
            values[f.name] = build(hints[f.name], args, prefix=f"{name}_")
            continue
        value = getattr(args, name)
        tp, _ = _unwrap(hints[f.name])
        if typing.get_origin(tp) is tuple and value is not None:
            if f.metadata.get("comma"):
                value = [v for word in value for v in word.split(",") if v]
            value = tuple(value)
        values[f.name] = value
    return cls(**values)
