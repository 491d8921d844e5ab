"""A small s-expression reader that keeps the position of every token.

PDDL and the companion file share this syntax. unified-planning reads the PDDL itself; this
reader exists so that every error can point at ``file:line:col``, which the libraries' readers
do not report for semantic errors.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from selfassess.domains import limits
from selfassess.domains.errors import DomainError, Position
from selfassess.domains.limits import LimitError


@dataclass(frozen=True)
class Sym:
    """An atom of the text: a name, a variable (``?x``), a keyword (``:body``) or a number."""

    text: str
    pos: Position

    @property
    def lower(self) -> str:
        """The symbol in lower case: PDDL names are case-insensitive."""
        return self.text.lower()


@dataclass(frozen=True)
class SList:
    """A parenthesised list of expressions."""

    items: tuple[SExp, ...]
    pos: Position
    end: Position = field(compare=False)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[SExp]:
        return iter(self.items)

    def head(self) -> str | None:
        """The lower-cased first symbol, or None when the list is empty or starts with a list."""
        if self.items and isinstance(self.items[0], Sym):
            return self.items[0].lower
        return None


SExp = Sym | SList


def _tokens(text: str, path: str) -> Iterator[tuple[str, Position]]:
    line, col, i, n = 1, 1, 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\n":
            line, col, i = line + 1, 1, i + 1
        elif ch.isspace():
            col, i = col + 1, i + 1
        elif ch == ";":
            while i < n and text[i] != "\n":
                i += 1
        elif ch in "()":
            yield ch, Position(path, line, col)
            col, i = col + 1, i + 1
        else:
            start, start_col = i, col
            while i < n and not text[i].isspace() and text[i] not in "();":
                i, col = i + 1, col + 1
            yield text[start:i], Position(path, line, start_col)


def parse(text: str, path: str) -> list[SExp]:
    """Read every top-level expression of ``text``; ``path`` names the file in errors.

    Lists may nest :data:`limits.NESTING` deep: every reader after this one (ours and
    unified-planning's) walks them recursively, so a deeper file is refused here, at the
    list that goes too deep."""
    stack: list[tuple[Position, list[SExp]]] = []
    top: list[SExp] = []
    deepest = limits.NESTING.value()
    for tok, pos in _tokens(text, path):
        if tok == "(":
            if len(stack) >= deepest:
                raise LimitError(f"lists nest more than {deepest} deep here "
                                 f"({limits.NESTING.how()})", pos)
            stack.append((pos, []))
        elif tok == ")":
            if not stack:
                raise DomainError("unbalanced ')': no '(' is open here", pos)
            start, items = stack.pop()
            node = SList(tuple(items), start, pos)
            (stack[-1][1] if stack else top).append(node)
        else:
            (stack[-1][1] if stack else top).append(Sym(tok, pos))
    if stack:
        raise DomainError("unbalanced '(': this list is never closed", stack[-1][0])
    return top


def parse_file(path: str) -> list[SExp]:
    """Read a file of s-expressions, with errors that name it."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise DomainError(f"cannot read file: {exc.strerror}", Position(path, 1, 1)) from exc
    except UnicodeDecodeError as exc:
        raise DomainError("file is not UTF-8 text", Position(path, 1, 1)) from exc
    return parse(text, path)


def keyword_sections(
    node: SList, start: int, allowed: dict[str, str]
) -> dict[str, tuple[Sym, SExp]]:
    """Split ``:key value`` pairs of ``node.items[start:]``.

    ``allowed`` maps each accepted keyword to a short description, used to list the valid
    choices when an unknown or repeated keyword appears.
    """
    out: dict[str, tuple[Sym, SExp]] = {}
    items = node.items[start:]
    i = 0
    while i < len(items):
        key = items[i]
        if not isinstance(key, Sym) or not key.text.startswith(":"):
            raise DomainError(
                f"expected a keyword, found {describe(key)}; valid keywords: "
                + ", ".join(sorted(allowed)),
                key.pos,
            )
        if key.lower not in allowed:
            raise DomainError(
                f"unknown keyword '{key.text}'; valid keywords: " + ", ".join(sorted(allowed)),
                key.pos,
            )
        if key.lower in out:
            raise DomainError(f"keyword '{key.text}' given twice", key.pos)
        if i + 1 >= len(items):
            raise DomainError(f"keyword '{key.text}' has no value", key.pos)
        out[key.lower] = (key, items[i + 1])
        i += 2
    return out


def describe(node: SExp) -> str:
    """A short quotation of an expression for error messages."""
    if isinstance(node, Sym):
        return f"'{node.text}'"
    head = node.head()
    return f"a list '({head} ...)'" if head else "a list"
