"""What the learned model's conditions miss: atoms and contexts that split outcomes.

The model keys an action by its ground arguments (or their types) and the set of
pre-condition disjuncts Π that held (docs/reference/semantics.md); everything else in the
before-state
is ignored. :func:`diagnose` looks, for each key with enough observations, at what it ignores:

- each atom of the before-state that Π does not mention under the call's binding, present in
  some but not all of the key's observations;
- the context the action ran in: each prefix of the observation's ``path`` (the script or
  plan position, ``assemble(robot, caddy) / 2:fetch(robot, screw2, caddy) / 7:place(...)``)
  where it varies;
- drift: the older half of the key's observations against the newer half (by ``time``, or
  the order they were recorded in where a time is missing).

Each candidate is a 2×2 table (candidate present or absent × the action succeeded, every
success group, or not) tested with Fisher's exact test; all tests of one run form one family,
and Benjamini–Hochberg at ``alpha`` decides which are findings. Candidates that split a key's
observations the same way (or as each other's complement) are one test, their names kept.
A key whose outcome never varies has nothing to split and is not tested.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

from selfassess.assess.experience.loading import Experience
from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.outcomes import classify
from selfassess.domains.ground import pre_set, pre_set_text
from selfassess.domains.model import Action, Atom, Conj, Domain, binding_of

Kind = Literal["atom", "context", "drift"]
Level = Literal["ground", "typed"]
MIN_COUNT = 20  # observations a key needs before its splits are tested
ALPHA = 0.05


@dataclass(frozen=True)
class Side:
    """One row of a 2×2 table: the observations on one side of a split."""

    label: str
    n: int
    successes: int

    @property
    def rate(self) -> float:
        """The side's success rate."""
        return self.successes / self.n


@dataclass(frozen=True)
class SplitTest:
    """One Fisher's exact test of one candidate on one key, with its BH-adjusted q."""

    kind: Kind
    level: Level
    action: str
    key: str
    pre: str
    candidate: str
    equivalent: tuple[str, ...]
    sides: tuple[Side, Side]
    p: float
    q: float
    suggestion: str


@dataclass(frozen=True)
class Diagnosis:
    """Every test of a run, smallest q first; ``findings`` are those with q ≤ ``alpha``."""

    experience: str
    alpha: float
    min_count: int
    keys: int
    varying: int
    tests: tuple[SplitTest, ...]

    @property
    def findings(self) -> tuple[SplitTest, ...]:
        """The tests beyond chance at ``alpha`` (Benjamini–Hochberg)."""
        return tuple(t for t in self.tests if t.q <= self.alpha)

    @property
    def others(self) -> tuple[SplitTest, ...]:
        """The tests that are not findings, smallest q first."""
        return tuple(t for t in self.tests if t.q > self.alpha)

    @property
    def by_kind(self) -> dict[str, int]:
        """How many tests of each kind the family holds: a kind with none is a kind of
        candidate the experience never let vary (an atom the recorder does not write)."""
        return {k: sum(t.kind == k for t in self.tests) for k in ("atom", "context", "drift")}


@dataclass(frozen=True)
class _Obs:
    """What a test needs of an observation: success, its candidates, and when."""

    ok: bool
    args: tuple[str, ...]
    atoms: frozenset[str]
    contexts: frozenset[str]
    order: tuple[str, int]


@dataclass(frozen=True)
class _Key:
    level: Level
    action: Action
    label: str
    piset: frozenset[int]


def bh(pvalues: Sequence[float]) -> list[float]:
    """Benjamini–Hochberg adjusted p-values (q) of one family of tests, in their order."""
    if not pvalues:
        return []
    from scipy.stats import false_discovery_control

    return [float(q) for q in false_discovery_control(list(pvalues), method="bh")]


def fisher(table: tuple[tuple[int, int], tuple[int, int]]) -> float:
    """The two-sided p-value of Fisher's exact test of a 2×2 table of counts."""
    from scipy.stats import fisher_exact

    return float(fisher_exact(table, alternative="two-sided").pvalue)


def diagnose(domain: Domain, experience: Experience, objects: Mapping[str, str], *,
             alpha: float = ALPHA, min_count: int = MIN_COUNT) -> Diagnosis:
    """SplitTest every key of the learned model with at least ``min_count`` observations, ground
    and typed (``objects`` gives the types; a typed key of one ground key is that key)."""
    grouped = _keys(domain, experience.observations, objects)
    keys = {k: v for k, v in grouped.items() if len(v) >= min_count}
    varying = {k: v for k, v in keys.items() if 0 < sum(o.ok for o in v) < len(v)}
    raw = [t for k, obs in sorted(varying.items(), key=lambda kv: (kv[0].level, kv[0].label))
           for t in _tests(domain, k, obs)]
    qs = bh([t.p for t in raw])
    tests = sorted((_with_q(t, q) for t, q in zip(raw, qs, strict=True)),
                   key=lambda t: (t.q, t.p, t.key, t.candidate))
    return Diagnosis(experience.description, alpha, min_count, len(keys), len(varying),
                     tuple(tests))


def _with_q(t: SplitTest, q: float) -> SplitTest:
    return SplitTest(t.kind, t.level, t.action, t.key, t.pre, t.candidate, t.equivalent, t.sides,
                t.p, q, t.suggestion)


def _keys(domain: Domain, observations: Iterable[Observation], objects: Mapping[str, str]
          ) -> dict[_Key, list[_Obs]]:
    """The observations of each ground key, and of each typed key holding two ground keys
    or more (a typed key of one is its ground key again)."""
    ground: dict[_Key, list[_Obs]] = defaultdict(list)
    typed: dict[_Key, list[_Obs]] = defaultdict(list)
    members: dict[_Key, set[tuple[str, ...]]] = defaultdict(set)
    grounded: dict[tuple[str, tuple[str, ...]], _Ground] = {}
    for i, obs in enumerate(observations):
        action = domain.actions.get(obs.action)
        if action is None or len(obs.args) != len(action.params):
            continue  # another domain's action: not this model's
        piset = pre_set(action, obs.args, obs.before)
        pre = pre_set_text(action, piset)
        item = _item(action, obs, i, grounded)
        call = f"{action.name}({', '.join(obs.args)}) [{pre}]"
        types = ", ".join(objects.get(a, "?") for a in obs.args)
        tkey = _Key("typed", action, f"{action.name}({types}) [{pre}]", piset)
        ground[_Key("ground", action, call, piset)].append(item)
        typed[tkey].append(item)
        members[tkey].add(obs.args)
    return {**ground, **{k: v for k, v in typed.items() if len(members[k]) > 1}}


_Ground = tuple[frozenset[Atom], dict[str, str]]


def _ground(action: Action, args: tuple[str, ...]) -> _Ground:
    """The atoms Π mentions under a call's binding, and the map from its arguments back to
    the action's parameters (a repeated argument: the first parameter names it)."""
    b = binding_of(action.params, args)
    lift: dict[str, str] = {}
    for p, a in zip(action.params, args, strict=True):
        lift.setdefault(a, p.name)
    return frozenset(lit.atom.ground(b) for c in action.pre for lit in c), lift


def _item(action: Action, obs: Observation, index: int,
          grounded: dict[tuple[str, tuple[str, ...]], _Ground]) -> _Obs:
    """The candidates of one observation: the atoms of its before-state that Π does not
    mention, written with the action's parameters for its arguments; its path's prefixes."""
    key = (action.name, obs.args)
    if key not in grounded:  # the same for every observation of the call: ground once
        grounded[key] = _ground(action, obs.args)
    mentioned, lift = grounded[key]
    atoms = frozenset(str(Atom(a.pred, tuple(lift.get(x, x) for x in a.args)))
                      for a in obs.before if a not in mentioned)
    segments = [s.strip() for s in obs.path.split(" / ")] if obs.path else []
    contexts = {" / ".join(segments[:k]) for k in range(1, len(segments) + 1)}
    contexts.add(f"tag '{obs.tag}'")  # where several tags are read: train against eval
    return _Obs(all(classify(action, obs.args, obs.after).groups_ok), obs.args, atoms,
                frozenset(contexts), (_when(obs.time), index))


def _when(time: str | None) -> str:
    """A sortable time, or "" where there is none (then the recording order decides)."""
    if not time:
        return ""
    try:
        return datetime.fromisoformat(time).isoformat()
    except ValueError:
        return ""


def _tests(domain: Domain, key: _Key, obs: list[_Obs]) -> list[SplitTest]:
    """The atom and context tests of one key, one per distinct split, and its drift test."""
    out = []
    for mask, names in _splits(obs).items():
        kind: Kind = "atom" if names[0][0] == "atom" else "context"
        inside = [o for i, o in enumerate(obs) if i in mask]
        outside = [o for i, o in enumerate(obs) if i not in mask]
        label = names[0][1]
        sides = (_side(f"with {label}" if kind == "atom" else f"within {label}", inside),
                 _side(f"without {label}" if kind == "atom" else "elsewhere", outside))
        out.append(_test(kind, key, label, tuple(n for _, n in names[1:]), sides,
                         _suggest(domain, kind, key, label)))
    if key.level == "ground":  # a typed key's halves hold different objects in turn
        out.append(_drift(key, obs))
    return out


def _splits(obs: list[_Obs]) -> dict[frozenset[int], list[tuple[str, str]]]:
    """Each way a candidate splits the key's observations, with the candidates that split
    them so (atoms first, then shorter names); a split and its complement are one. A split
    that only tells ground arguments apart is not one the conditions miss: the ground keys
    learn those apart already."""
    present: dict[tuple[str, str], set[int]] = defaultdict(set)
    for i, o in enumerate(obs):
        for a in o.atoms:
            present[("atom", a)].add(i)
        for c in o.contexts:
            present[("context", c)].add(i)
    everyone = frozenset(range(len(obs)))
    by_args: dict[tuple[str, ...], set[int]] = defaultdict(set)
    for i, o in enumerate(obs):
        by_args[o.args].add(i)
    out: dict[frozenset[int], list[tuple[str, str]]] = {}
    for name in sorted(present, key=lambda n: (n[0], len(n[1]), n[1])):
        mask = frozenset(present[name])
        if not 0 < len(mask) < len(obs) or \
                all(g <= mask or not g & mask for g in by_args.values()):
            continue  # the same in every observation, or the arguments' split
        other = everyone - mask
        if other in out:
            out[other].append(name)
        else:
            out.setdefault(mask, []).append(name)
    return out


def _side(label: str, obs: Sequence[_Obs]) -> Side:
    return Side(label, len(obs), sum(o.ok for o in obs))


def _test(kind: Kind, key: _Key, candidate: str, equivalent: tuple[str, ...],
          sides: tuple[Side, Side], suggestion: str) -> SplitTest:
    a, b = sides
    p = fisher(((a.successes, a.n - a.successes), (b.successes, b.n - b.successes)))
    return SplitTest(kind, key.level, key.action.name, key.label,
                pre_set_text(key.action, key.piset), candidate, equivalent, sides, p, p,
                suggestion)


def _drift(key: _Key, obs: list[_Obs]) -> SplitTest:
    """The older half of the key's observations against the newer half."""
    by_time = all(o.order[0] for o in obs)
    ordered = sorted(obs, key=lambda o: o.order) if by_time else \
        sorted(obs, key=lambda o: o.order[1])
    half = len(ordered) // 2
    how = "by time" if by_time else "in recorded order"
    sides = (_side(f"newer half ({how})", ordered[half:]),
             _side(f"older half ({how})", ordered[:half]))
    return _test("drift", key, "older against newer", (), sides,
                 "the outcome changed over time: find what changed (a split of Π cannot "
                 "capture time), and learn from the newer observations if the robot did")


def _suggest(domain: Domain, kind: Kind, key: _Key, label: str) -> str:
    """How Π would learn the two sides apart: for an atom, a split of the disjunct that
    held; for a context, an atom that tells it apart must be recorded first."""
    name = key.action.name
    held = sorted(key.piset)
    which = f"Π_{held[0] + 1}" if len(key.action.pre) > 1 and held else "Π"
    if kind == "context":
        return (f"the before-state does not tell this context apart: record an atom that "
                f"holds within {label} and not elsewhere, then split {which} of {name} on it")
    conj: Conj = key.action.pre[held[0]] if held else ()
    atom = _parse_lifted(label)
    body = " ".join(_pddl_literal(lit.atom, lit.positive) for lit in conj)
    lead = f"(and {body} " if body else "(and "
    text = (f"split {which} of {name} on {label}: add {lead}{_pddl_literal(atom, True)}) / "
            f"{lead}{_pddl_literal(atom, False)}) as two disjuncts in its place")
    params = {p.name for p in key.action.params}
    loose = sorted({a for a in atom.args if a not in params and a not in domain.constants})
    if loose:
        text += (f" ({', '.join(loose)} is an object of the problem, not a constant of the "
                 "domain: the domain must name it as a parameter or a constant)")
    return text


def _parse_lifted(text: str) -> Atom:
    pred, _, rest = text.partition("(")
    args = tuple(a.strip() for a in rest.rstrip(")").split(",") if a.strip())
    return Atom(pred, args)


def _pddl_literal(atom: Atom, positive: bool) -> str:
    inner = f"({' '.join((atom.pred, *atom.args))})"
    return inner if positive else f"(not {inner})"


def to_json(d: Diagnosis, domain: Any, *, top: int = 0) -> dict[str, Any]:
    """The ``selfassess.diagnosis/1`` document of a diagnosis (docs/reference/json.md); ``top``: how
    many of the tests that are not findings to list too, smallest q first."""
    return {
        "schema": "selfassess.diagnosis/1",
        "experience": d.experience,
        "domain": domain,
        "alpha": d.alpha,
        "min_count": d.min_count,
        "keys": d.keys,
        "keys_varying": d.varying,
        "tests": len(d.tests),
        "tests_by_kind": d.by_kind,
        "findings": [_test_json(t) for t in d.findings],
        "closest": _test_json(d.tests[0]) if d.tests and not d.findings else None,
        "others": [_test_json(t) for t in d.others[:top]],
    }


def _test_json(t: SplitTest) -> dict[str, Any]:
    return {"kind": t.kind, "level": t.level, "action": t.action, "key": t.key, "pre": t.pre,
            "candidate": t.candidate, "equivalent": list(t.equivalent),
            "sides": [{"label": s.label, "n": s.n, "successes": s.successes, "rate": s.rate}
                      for s in t.sides],
            "p": t.p, "q": t.q, "suggestion": t.suggestion}
