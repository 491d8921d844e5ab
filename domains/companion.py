"""Reading the companion file: what PDDL has no place for.

Beside ``domain.pddl`` stands ``domain.assess``, in the same s-expression syntax::

    (define (assessment fetchit)
      (:domain fetchit)
      (:action carry
        :operating (not (dropped ?p))
        :groups ((arrive (at ?a ?l) (not (at ?a ?p)))
                 (keep (holding ?a ?p)))
        :failures ((dropped keep (and (not (holding ?a ?p)) (dropped ?p))))
        :prior (:success 0.9 :weight 2 :duration 20 4))
      (:script fetch
        :parameters (?a - agent ?p - part ?c - caddy)
        :precondition (at ?a ?c)
        :effect (in ?p ?c)
        :body ((goto ?a ?p ?c) ... (if (not (holding ?a ?p)) (goto 2)))))

``docs/guides/companion.md`` documents every keyword. The reader checks every name against the
PDDL domain and reports mistakes at their ``file:line:col``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from selfassess.domains import limits
from selfassess.domains.errors import DomainError, Position, choices
from selfassess.domains.formulas import (
    Signature,
    dnf_of,
    parse_typed_list,
    read_conjunction,
    read_formula,
    to_up,
)
from selfassess.domains.model import (
    TRUE,
    Call,
    Conj,
    Dnf,
    FailureMode,
    Goto,
    Param,
    Prior,
    Script,
    Step,
    SuccessGroup,
)
from selfassess.domains.pddl import PddlAction
from selfassess.domains.sexp import SExp, SList, Sym, describe, keyword_sections, parse_file

DEFAULT_MAX_STEPS = 1000
ACTION_KEYS = {":operating": "Ω", ":groups": "Σ groups", ":failures": "Φ", ":prior": "prior"}
SCRIPT_KEYS = {":parameters": "", ":precondition": "Π", ":operating": "Ω", ":effect": "Σ",
               ":failures": "Φ", ":body": "", ":max-steps": "", ":max-depth": ""}


@dataclass(frozen=True)
class ActionExtras:
    """The companion's additions to one PDDL action."""

    operating: Dnf
    groups: tuple[SuccessGroup, ...]
    failures: tuple[FailureMode, ...]
    prior: Prior | None


@dataclass(frozen=True)
class Companion:
    """Everything a companion file adds to a domain."""

    actions: dict[str, ActionExtras]
    scripts: dict[str, Script]
    default_problem: str | None


class _Reader:
    def __init__(self, path: str, domain_name: str, sig: Signature,
                 actions: Mapping[str, PddlAction], up_problem: Any) -> None:
        self.path = path
        self.domain_name = domain_name
        self.sig = sig
        self.actions = actions
        self.up = up_problem

    # formulas --------------------------------------------------------------------------
    def dnf(self, node: SExp, params: tuple[Param, ...]) -> Dnf:
        from unified_planning.model import Parameter

        tree = read_formula(node, {p.name: p.type for p in params}, self.sig)
        env = self.up.environment
        up_params = {p.name: Parameter(p.name[1:], self._up_type(p.type), env)
                     for p in params}
        return dnf_of(to_up(tree, self.up, up_params), env, node.pos)

    def _up_type(self, name: str) -> Any:
        if name == "object":
            return self.up.environment.type_manager.UserType("object")
        return self.up.user_type(name)

    def conj(self, node: SExp, params: tuple[Param, ...], what: str) -> Conj:
        return read_conjunction(node, {p.name: p.type for p in params}, self.sig, what=what)

    # file --------------------------------------------------------------------------------
    def read(self) -> Companion:
        nodes = parse_file(self.path)
        if len(nodes) != 1 or not isinstance(nodes[0], SList) or nodes[0].head() != "define":
            pos = nodes[0].pos if nodes else Position(self.path, 1, 1)
            raise DomainError("expected one '(define (assessment NAME) ...)'", pos)
        extras: dict[str, ActionExtras] = {}
        script_nodes: list[tuple[Sym, SList]] = []
        default_problem: str | None = None
        for item in nodes[0].items[2:]:
            head = item.head() if isinstance(item, SList) else None
            if head == ":domain":
                assert isinstance(item, SList)
                self._check_domain(item)
            elif head == ":problem":
                assert isinstance(item, SList)
                default_problem = self._problem(item)
            elif head == ":action":
                assert isinstance(item, SList)
                name, ex = self._action(item)
                extras[name] = ex
            elif head == ":script":
                assert isinstance(item, SList)
                script_nodes.append((self._name(item, "script"), item))
            else:
                raise DomainError(f"unexpected {describe(item)}; valid sections: :domain, "
                                  ":problem, :action, :script", item.pos)
        # Scripts may call scripts defined later: read all signatures first.
        sigs: dict[str, tuple[Param, ...]] = {}
        for sym, node in script_nodes:
            if sym.lower in sigs or sym.lower in self.actions:
                raise DomainError(f"'{sym.text}' is already defined as an action or script",
                                  sym.pos)
            sigs[sym.lower] = self._params(node)
        scripts = {sym.lower: self._script(sym, node, sigs) for sym, node in script_nodes}
        _check_recursion(scripts)
        return Companion(extras, scripts, default_problem)

    def _problem(self, item: SList) -> str:
        """``(:problem problems/x.pddl)``: the problem used when none is named."""
        psym = item.items[1] if len(item.items) == 2 else None
        if not isinstance(psym, Sym):
            raise DomainError("':problem' takes one path, relative to this file", item.pos)
        path = os.path.join(os.path.dirname(self.path), psym.text.strip('"'))
        if not os.path.isfile(path):
            raise DomainError(f"default problem '{psym.text}' does not exist", psym.pos)
        return path

    def _check_domain(self, item: SList) -> None:
        dsym = item.items[1] if len(item.items) == 2 else None
        if not isinstance(dsym, Sym) or dsym.lower != self.domain_name:
            raise DomainError(f"companion is for domain {describe(dsym or item)}, but the "
                              f"domain read is '{self.domain_name}'", (dsym or item).pos)

    def _name(self, node: SList, kind: str) -> Sym:
        if len(node.items) < 2 or not isinstance(node.items[1], Sym):
            raise DomainError(f"expected '(:{kind} NAME ...)'", node.pos)
        sym = node.items[1]
        assert isinstance(sym, Sym)
        return sym

    # actions -----------------------------------------------------------------------------
    def _action(self, node: SList) -> tuple[str, ActionExtras]:
        sym = self._name(node, "action")
        act = self.actions.get(sym.lower)
        if act is None:
            raise DomainError(f"unknown action '{sym.text}'; actions of the domain: "
                              f"{choices(self.actions)}", sym.pos)
        keys = keyword_sections(node, 2, ACTION_KEYS)
        operating = self.dnf(keys[":operating"][1], act.params) if ":operating" in keys \
            else TRUE
        groups = self._groups(keys[":groups"][1], act) if ":groups" in keys \
            else (SuccessGroup("success", act.effects),)
        failures = self._failures(keys[":failures"][1], act.params, groups) \
            if ":failures" in keys else ()
        prior = self._prior(keys[":prior"][1]) if ":prior" in keys else None
        return act.name, ActionExtras(operating, groups, failures, prior)

    def _groups(self, node: SExp, act: PddlAction) -> tuple[SuccessGroup, ...]:
        if not isinstance(node, SList) or not node.items:
            raise DomainError("':groups' takes a list of groups '(NAME literal ...)'", node.pos)
        groups: list[SuccessGroup] = []
        used: dict[str, str] = {}
        effects = {str(lit): lit for lit in act.effects}
        for g in node.items:
            if not isinstance(g, SList) or len(g.items) < 2 or not isinstance(g.items[0], Sym):
                raise DomainError("a group is '(NAME literal ...)'", g.pos)
            gname = g.items[0].lower
            lits: list[Any] = []
            for lnode in g.items[1:]:
                for lit in self.conj(lnode, act.params, f"group '{gname}'"):
                    if str(lit) not in effects:
                        raise DomainError(
                            f"'{lit}' is not an effect of '{act.name}'; its effects: "
                            f"{choices(effects)}", lnode.pos)
                    if str(lit) in used:
                        raise DomainError(f"'{lit}' is already in group '{used[str(lit)]}'",
                                          lnode.pos)
                    used[str(lit)] = gname
                    lits.append(lit)
            groups.append(SuccessGroup(gname, tuple(lits)))
        missing = [k for k in effects if k not in used]
        if missing:
            raise DomainError(f"the groups of '{act.name}' leave out effect(s) "
                              f"{', '.join(missing)}: every effect belongs to one group",
                              node.pos)
        return tuple(groups)

    def _failures(self, node: SExp, params: tuple[Param, ...],
                  groups: tuple[SuccessGroup, ...] | None) -> tuple[FailureMode, ...]:
        if not isinstance(node, SList):
            raise DomainError("':failures' takes a list of '(NAME [GROUP] formula)'", node.pos)
        out: list[FailureMode] = []
        names = [g.name for g in groups] if groups else []
        for f in node.items:
            if not isinstance(f, SList) or len(f.items) not in (2, 3) \
                    or not isinstance(f.items[0], Sym):
                raise DomainError("a failure mode is '(NAME [GROUP] formula)'", f.pos)
            fname = f.items[0].lower
            if fname == "success":
                raise DomainError("a failure mode cannot be named 'success'", f.items[0].pos)
            if any(m.name == fname for m in out):
                raise DomainError(f"failure mode '{fname}' is declared twice", f.items[0].pos)
            group = ""
            if groups is not None:
                if len(f.items) == 3:
                    gsym = f.items[1]
                    if not isinstance(gsym, Sym) or gsym.lower not in names:
                        raise DomainError(f"unknown group {describe(gsym)}; groups: "
                                          f"{choices(names)}", gsym.pos)
                    group = gsym.lower
                elif len(names) == 1:
                    group = names[0]
                else:
                    raise DomainError(f"failure mode '{fname}' must name its group; groups: "
                                      f"{choices(names)}", f.pos)
            elif len(f.items) == 3:
                raise DomainError("a script's failure mode is '(NAME formula)'", f.pos)
            lits = self.conj(f.items[-1], params, f"failure mode '{fname}'")
            out.append(FailureMode(fname, group, lits))
        return tuple(out)

    def _prior(self, node: SExp) -> Prior:
        if not isinstance(node, SList):
            raise DomainError("':prior' takes '(:success P :weight W :duration MEAN STD)'",
                              node.pos)
        keys = keyword_sections(node, 0, {":success": "", ":weight": "", ":duration": ""})
        for k in (":success", ":duration"):
            if k not in keys:
                raise DomainError(f"':prior' needs '{k}'", node.pos)
        p = self._number(keys[":success"][1], 0.0, 1.0, ":success")
        w = self._number(keys[":weight"][1], 1e-9, 1e9, ":weight") if ":weight" in keys \
            else 2.0
        dur = keys[":duration"][1]
        if isinstance(dur, Sym):
            mean, std = self._number(dur, 0.0, 1e9, ":duration"), 0.0
        else:
            if len(dur.items) != 2:
                raise DomainError("':duration' takes MEAN or (MEAN STD) in seconds", dur.pos)
            mean = self._number(dur.items[0], 0.0, 1e9, ":duration mean")
            std = self._number(dur.items[1], 0.0, 1e9, ":duration std")
        return Prior(p, w, mean, std)

    def _number(self, node: SExp, lo: float, hi: float, what: str) -> float:
        try:
            if not isinstance(node, Sym):
                raise ValueError
            value = float(node.text)
        except ValueError:
            raise DomainError(f"{what} must be a number, found {describe(node)}",
                              node.pos) from None
        if not lo <= value <= hi:
            raise DomainError(f"{what} must lie in [{lo:g}, {hi:g}], found {value:g}", node.pos)
        return value

    def _int(self, node: SExp, what: str) -> int:
        if not isinstance(node, Sym) or not node.text.isdigit() or int(node.text) < 1:
            raise DomainError(f"{what} must be a whole number of at least 1, found "
                              f"{describe(node)}", node.pos)
        return int(node.text)

    def _bound(self, keys: Mapping[str, tuple[Sym, SExp]], limit: limits.Limit) -> int:
        """``:max-steps`` or ``:max-depth``, within its documented limit: every run may go
        that many steps (or calls) deep, so the bound is checked here, as the file is read."""
        node = keys[limit.name][1]
        value = self._int(node, limit.name)
        limits.check(limit, value, limit.name, node.pos)
        return value

    # scripts -----------------------------------------------------------------------------
    def _params(self, node: SList) -> tuple[Param, ...]:
        keys = keyword_sections(node, 2, SCRIPT_KEYS)
        if ":parameters" not in keys:
            return ()
        plist = keys[":parameters"][1]
        if not isinstance(plist, SList):
            raise DomainError("':parameters' takes a list such as (?a - agent)", plist.pos)
        return tuple(Param(s.lower, t) for s, t in
                     parse_typed_list(plist, variables=True, types=self.sig.types,
                                      what="the parameters of a script"))

    def _script(self, sym: Sym, node: SList, sigs: dict[str, tuple[Param, ...]]) -> Script:
        keys = keyword_sections(node, 2, SCRIPT_KEYS)
        params = sigs[sym.lower]
        pre = self.dnf(keys[":precondition"][1], params) if ":precondition" in keys else TRUE
        operating = self.dnf(keys[":operating"][1], params) if ":operating" in keys else TRUE
        effect = self.conj(keys[":effect"][1], params, f"the effect of '{sym.text}'") \
            if ":effect" in keys else ()
        failures = self._failures(keys[":failures"][1], params, None) \
            if ":failures" in keys else ()
        if ":body" not in keys or not isinstance(keys[":body"][1], SList):
            raise DomainError(f"script '{sym.text}' needs ':body (step ...)'", sym.pos)
        body = self._body(keys[":body"][1], params, sigs)
        max_steps = self._bound(keys, limits.SCRIPT_STEPS) if ":max-steps" in keys \
            else DEFAULT_MAX_STEPS
        max_depth = self._bound(keys, limits.SCRIPT_DEPTH) if ":max-depth" in keys else None
        return Script(sym.lower, params, pre, operating, effect, failures, body, max_steps,
                      max_depth, sym.pos)

    def _body(self, node: SExp, params: tuple[Param, ...],
              sigs: dict[str, tuple[Param, ...]]) -> tuple[Step, ...]:
        assert isinstance(node, SList)
        if not node.items:
            raise DomainError("a script body needs at least one step", node.pos)
        steps: list[Step] = []
        gotos: list[tuple[int, SExp]] = []
        for item in node.items:
            if not isinstance(item, SList) or not item.items \
                    or not isinstance(item.items[0], Sym):
                raise DomainError(f"a step is '(action arg ...)' or '(if FORMULA (goto N))', "
                                  f"found {describe(item)}", item.pos)
            if item.head() == "if":
                target = item.items[2] if len(item.items) == 3 else None
                if not isinstance(target, SList) or target.head() != "goto" \
                        or len(target.items) != 2:
                    raise DomainError("a conditional step is '(if FORMULA (goto N))'", item.pos)
                n = self._int(target.items[1], "a goto target")
                gotos.append((n, target.items[1]))
                steps.append(Goto(self.dnf(item.items[1], params), n, item.pos))
            else:
                steps.append(self._call(item, params, sigs))
        for n, tnode in gotos:
            if not 1 <= n <= len(steps):
                raise DomainError(f"goto target {n} is out of range; valid steps: 1 to "
                                  f"{len(steps)}", tnode.pos)
        return tuple(steps)

    def _call(self, item: SList, params: tuple[Param, ...],
              sigs: dict[str, tuple[Param, ...]]) -> Call:
        head = item.items[0]
        assert isinstance(head, Sym)
        name = head.lower
        callee = self.actions[name].params if name in self.actions else sigs.get(name)
        if callee is None:
            raise DomainError(f"unknown action or script '{head.text}'; valid: "
                              f"{choices([*self.actions, *sigs])}", head.pos)
        args = item.items[1:]
        if len(args) != len(callee):
            raise DomainError(f"'{name}' takes {len(callee)} argument(s) "
                              f"({' '.join(p.name + ' - ' + p.type for p in callee)}), "
                              f"given {len(args)}", head.pos)
        scope = {p.name: p.type for p in params}
        out: list[str] = []
        for arg, want in zip(args, callee, strict=True):
            if not isinstance(arg, Sym):
                raise DomainError(f"argument must be a name, found {describe(arg)}", arg.pos)
            if arg.lower.startswith("?"):
                if arg.lower not in scope:
                    raise DomainError(f"unknown variable '{arg.text}'; variables in scope: "
                                      f"{choices(scope)}", arg.pos)
                typ = scope[arg.lower]
            elif arg.lower in self.sig.objects:
                typ = self.sig.objects[arg.lower]
            else:
                raise DomainError(f"unknown object '{arg.text}'; a script names its "
                                  f"parameters or domain constants: "
                                  f"{choices([*scope, *self.sig.objects])}", arg.pos)
            if not self.sig.is_subtype(typ, want.type):
                raise DomainError(f"type mismatch: '{arg.text}' is a {typ}, but argument "
                                  f"{want.name} of '{name}' must be a {want.type}", arg.pos)
            out.append(arg.lower)
        return Call(name, tuple(out), head.pos)


def _check_recursion(scripts: dict[str, Script]) -> None:
    """A script that can reach itself through calls must declare ``:max-depth``."""
    def visit(name: str, path: list[tuple[str, Position]]) -> None:
        for step in scripts[name].body:
            if not isinstance(step, Call) or step.name not in scripts:
                continue
            names = [n for n, _ in path]
            if step.name in names:
                cycle = [*names[names.index(step.name):], step.name]
                unbounded = [n for n in cycle if scripts[n].max_depth is None]
                if unbounded:
                    raise DomainError(
                        f"script '{step.name}' calls itself ({' -> '.join(cycle)}) without a "
                        f"bound; add ':max-depth N' to '{unbounded[0]}'", step.pos)
                continue
            visit(step.name, [*path, (step.name, step.pos)])

    for name in scripts:
        visit(name, [(name, scripts[name].pos)])


def read_companion(path: str, domain_name: str, sig: Signature,
                   actions: Mapping[str, PddlAction], up_problem: Any) -> Companion:
    """Read and check a companion file against its PDDL domain."""
    return _Reader(path, domain_name, sig, actions, up_problem).read()
