"""Property tests (Hypothesis) of the Python front: random parameter tables, action arrays and
call orders never crash the interpreter or change a later episode. Every input is either refused
with marl's message (a Python exception naming the key, the copy or the agent, and what is
allowed) or accepted and equal to what C++ gives by another route: the same table read from a
TOML file, the same actions stepped through the single-environment API, or a twin environment
that only ever saw the accepted calls.

Runs are deterministic (derandomize=True) and bounded (max_examples); the inputs that could kill
the interpreter (threads sharing one VectorEnv, extreme parameter values) run in a subprocess,
so that a crash fails its test instead of ending the pytest run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
import tempfile
import textwrap
import threading
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import marlcpp

# The registry's scenarios, read before any test loads a plugin.
SCENARIOS = marlcpp.scenario_names()
DECLARED = {entry["name"]: entry["params"] for entry in marlcpp.scenarios()}
INT64 = (-(2**63), 2**63 - 1)
UINT64_MAX = 2**64 - 1
# make_env's and VectorEnv's own arguments: a parameter keyword of that name would be theirs.
RESERVED = {"name", "config", "run_seed", "params", "num_envs", "num_threads", "copy"}
# Short episodes, so that a few dozen steps cross episode ends (and auto-resets).
SHORT = {
    "uavbs": {"users": {"count": 8}, "episode": {"max_steps": 4}},
    "spread": {"max_steps": 5},
    "cartpole": {"max_steps": 8},
    "matrix_game": {"steps": 2},
}


def bounded(examples: int):
    """Deterministic, bounded runs: the same examples every time, no example database."""
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def outcome(make: Callable[[], Any]) -> tuple[Any, BaseException | None]:
    try:
        return make(), None
    except Exception as error:  # noqa: BLE001 (the property decides which types are right)
        return None, error


# ---- The declared parameters, as rules this file can check values against ----------------------

NUMBER = r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?"


@dataclasses.dataclass(frozen=True)
class Rule:
    """What a parameter's declaration allows (its `allowed` text, parsed)."""
    kind: str  # "int", "real", "bool", "enum", "string", "array" or "tables"
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    length: int | None = None  # an array's fixed number of elements
    item: Rule | None = None  # an array's elements


def parse_bounds(text: str) -> dict:
    text = text.strip()
    if not text:
        return {}
    if match := re.fullmatch(rf"in ([\[(])({NUMBER}), ({NUMBER})([\])])", text):
        return {"low": float(match[2]), "high": float(match[3]), "low_open": match[1] == "(",
                "high_open": match[4] == ")"}
    match = re.fullmatch(rf"(>=|>|<=|<) ({NUMBER})", text)
    assert match, f"a bound this test does not know: {text!r}"
    limit = float(match[2])
    return {">=": {"low": limit}, ">": {"low": limit, "low_open": True},
            "<=": {"high": limit}, "<": {"high": limit, "high_open": True}}[match[1]]


def parse_rule(allowed: str) -> Rule:
    if allowed == "true or false":
        return Rule("bool")
    if allowed == "a string":
        return Rule("string")
    if allowed.startswith("one of "):
        return Rule("enum", choices=tuple(re.findall(r'"([^"]*)"', allowed)))
    if allowed.startswith("an array of tables"):
        return Rule("tables")
    if match := re.fullmatch(r"an array of (?:(\d+) )?(.*)", allowed):
        rest = match[2]
        for plural, one in (("integers", "an integer"), ("real numbers", "a real number"), ("arrays of", "an array of")):
            if rest.startswith(plural):
                item = parse_rule(one + rest[len(plural):])
                return Rule("array", length=int(match[1]) if match[1] else None, item=item)
    if match := re.fullmatch(r"(an integer|a real number)(.*)", allowed):
        return Rule("int" if match[1] == "an integer" else "real", **parse_bounds(match[2]))
    raise AssertionError(f"a declaration this test does not know: {allowed!r}")


@dataclasses.dataclass(frozen=True)
class Param:
    key: str  # "users.count"
    rule: Rule
    default: Any
    allowed: str  # the declaration's own words, which marl's messages quote


PARAMS = {name: {p["key"]: Param(p["key"], parse_rule(p["allowed"]), p["default"], p["allowed"]) for p in params}
          for name, params in DECLARED.items()}


def within(rule: Rule, value: float) -> bool:
    if rule.low is not None and (value < rule.low or (rule.low_open and value == rule.low)):
        return False
    return not (rule.high is not None and (value > rule.high or (rule.high_open and value == rule.high)))


def conforms(rule: Rule, value: Any) -> bool:
    """Whether the key's own check passes `value` (a Python value; cross-checks between keys aside)."""
    if rule.kind == "bool":
        return isinstance(value, bool)
    if rule.kind == "string":
        return isinstance(value, str)
    if rule.kind == "enum":
        return isinstance(value, str) and value in rule.choices
    if rule.kind == "tables":  # the tables' own keys are not declared here: any list of tables may pass
        return isinstance(value, (list, tuple)) and all(isinstance(item, dict) for item in value)
    if rule.kind == "array":
        return (isinstance(value, (list, tuple)) and (rule.length is None or len(value) == rule.length)
                and all(conforms(rule.item, item) for item in value))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    if isinstance(value, int) and not INT64[0] <= value <= INT64[1]:
        return False
    if rule.kind == "real" and not math.isfinite(value):
        return False
    if rule.kind == "int" and not isinstance(value, int):
        return False
    return within(rule, value)


def valid_value(rule: Rule) -> st.SearchStrategy:
    """Values the key's check passes, of modest size (a scenario stays quick to build)."""
    if rule.kind == "bool":
        return st.booleans()
    if rule.kind == "enum":
        return st.sampled_from(rule.choices)
    if rule.kind == "int":
        low = -20 if rule.low is None else math.ceil(rule.low) + (1 if rule.low_open else 0)
        high = low + 20 if rule.high is None else min(math.floor(rule.high), low + 20)
        values = st.integers(low, high)
        if rule.high is not None and rule.high <= 1000:
            values = values | st.just(int(rule.high))
        return values
    if rule.kind == "real":
        low = -1e3 if rule.low is None else rule.low
        high = max(low, 0.0) + 1e3 if rule.high is None else rule.high
        reals = st.floats(low, high, exclude_min=rule.low_open and rule.low is not None,
                          exclude_max=rule.high_open and rule.high is not None, allow_nan=False,
                          allow_infinity=False, allow_subnormal=False)
        integers = st.integers(math.ceil(low), math.floor(high)).filter(lambda v: within(rule, v))
        return reals | integers if math.ceil(low) <= math.floor(high) else reals
    if rule.kind == "array":
        return st.lists(valid_value(rule.item), min_size=rule.length or 0, max_size=rule.length or 3)
    raise AssertionError(rule.kind)  # strings and tables: only their defaults are drawn


WRONG_TYPES = ["text", [1], [[1.5]], {"a": 1}, {}, None, 1.5, True, 7, [True], b"bytes", {1, 2}]


def invalid_value(rule: Rule) -> st.SearchStrategy:
    """Values the key's own check refuses: wrong types, out of range, outside int64, NaN."""
    options = [st.sampled_from(WRONG_TYPES)]
    if rule.kind == "int":
        options += [st.integers(*INT64), st.sampled_from([2**63, -(2**63) - 1, 2**64])]
        options += [st.just(int(bound) + step) for bound, step in ((rule.low, -1), (rule.high, 1)) if bound is not None]
    if rule.kind == "real":
        options += [st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(allow_nan=False, allow_infinity=False)]
        for bound, is_open, outward in ((rule.low, rule.low_open, -math.inf), (rule.high, rule.high_open, math.inf)):
            if bound is not None:
                options.append(st.just(bound if is_open else math.nextafter(bound, outward)))
    if rule.kind == "enum":
        options.append(st.text(max_size=8))
    if rule.kind == "array":
        if rule.length:
            options.append(st.lists(valid_value(rule.item), min_size=rule.length + 1, max_size=rule.length + 1))
        options.append(st.lists(invalid_value(rule.item), min_size=1, max_size=2))
    return st.one_of(options).filter(lambda value: not conforms(rule, value))


def unspeakable(text: str) -> bool:
    """A string no parameter can hold: a NUL, or a lone surrogate (not UTF-8)."""
    return "\x00" in text or any(0xD800 <= ord(c) <= 0xDFFF for c in text)


def refusal_words(rule: Rule, allowed: str, value: Any) -> str:
    """The words of marl's message for a value the key's check refuses."""
    def odd(item):  # the first part of `value` that Python cannot hand to C++ at all
        if isinstance(item, (list, tuple)):
            return next((found for found in map(odd, item) if found), None)
        if isinstance(item, dict):
            return next((found for found in map(odd, item.values()) if found), None)
        if isinstance(item, str) and unspeakable(item):
            return "holds a"
        if isinstance(item, (bool, float, str)):
            return None
        if isinstance(item, int):
            return None if INT64[0] <= item <= INT64[1] else "is outside TOML's integers"
        return "is not a parameter value"
    return odd(value) or f"expected {allowed}"


def present(value: Any, form: int) -> Any:
    """`value` as a caller may write it: Python's own (form 0), NumPy scalars and arrays (1), or
    tuples for lists (2). The bindings hand each to C++ as its Python value."""
    if form == 0:
        return value
    if isinstance(value, list):
        if form == 2:
            return tuple(present(item, form) for item in value)
        try:
            array = np.array(value)
        except ValueError:  # ragged
            array = None
        if array is not None and array.dtype.kind in "iufb" and array.ndim >= 1 and array.tolist() == value and \
                all(type(a) is type(b) for a, b in zip(np.ravel(array).tolist(), flatten(value))):
            return array
        return [present(item, form) for item in value]
    if isinstance(value, bool):
        return np.bool_(value)
    if isinstance(value, int) and INT64[0] <= value <= INT64[1]:
        return np.int64(value)
    if isinstance(value, float):
        return np.float64(value)
    return value


def flatten(value):
    for item in value:
        if isinstance(item, list):
            yield from flatten(item)
        else:
            yield item


@st.composite
def placements(draw, table: dict[str, Any]) -> tuple[dict, dict]:
    """Splits {dotted key: value} between make_env's params= and its keywords, each key in a form
    Python may give it: dotted ("users.count"), nested dicts ({"users": {"count": ...}}) or a mix
    ({"users": {"x.y": ...}}); the forms of different keys merge where they meet."""
    params: dict = {}
    keywords: dict = {}
    for key, value in table.items():
        parts = key.split(".")
        split = draw(st.integers(0, len(parts) - 1))
        into_keywords = draw(st.booleans()) and parts[0] not in RESERVED
        node = keywords if into_keywords else params
        while split and isinstance(node.setdefault(parts[0], {}), dict):
            node = node[parts[0]]
            parts, split = parts[1:], split - 1
        node[".".join(parts)] = value
    return params, keywords


def lookup(tree: dict, key: str) -> Any:
    for part in key.split("."):
        tree = tree[part]
    return tree


def plain(value: Any) -> Any:
    """What C++ receives for `value`: NumPy's values as Python's, tuples as lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


# ---- The same table as a TOML file --------------------------------------------------------------

class Unwritable(Exception):
    """A Python value TOML has no spelling for (None, bytes, a set, an integer beyond 64 bits)."""


def toml_string(text: str) -> str:
    if unspeakable(text):
        raise Unwritable(text)
    out = []
    for char in text:
        code = ord(char)
        if char in '"\\':
            out.append("\\" + char)
        elif 0x20 <= code < 0x7F:
            out.append(char)
        else:
            out.append(f"\\u{code:04X}" if code <= 0xFFFF else f"\\U{code:08X}")
    return '"' + "".join(out) + '"'


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        if not INT64[0] <= value <= INT64[1]:
            raise Unwritable(value)
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_string(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise Unwritable(value)


def toml_config(folder: Path, name: str, table: dict[str, Any], run_seed: int) -> Path:
    lines = ["[run]", f"seed = {run_seed}", "[scenario]", f"name = {toml_string(name)}"]
    lines += [f"{key} = {toml_value(plain(value))}" for key, value in table.items()]
    path = folder / "run.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def after_origin(message: str) -> str:
    """marl's message without its origin ("make_env: ", "VectorEnv: ", "run.toml:3:1: "), which
    names the route, not the problem."""
    found = message.find("scenario.")
    return message[found:] if found >= 0 else message


# ---- Episodes compared ------------------------------------------------------------------------

def legal_pick(mask: np.ndarray, turn: int) -> int:
    legal = np.flatnonzero(mask)
    return int(legal[turn % len(legal)])


def assert_same_episodes(envs: list[marlcpp.ParallelEnv], vec: marlcpp.VectorEnv, seed: int, steps: int = 4) -> None:
    """The envs and the VectorEnv's single copy play the same first steps of seed's episode."""
    observations = [env.reset(seed=seed)[0] for env in envs]
    batch, _ = vec.reset(seed=seed)
    for turn in range(steps):
        for obs in observations[1:]:
            np.testing.assert_equal(obs, observations[0], err_msg=f"step {turn}")
        for env in envs[1:]:
            np.testing.assert_array_equal(env.state(), envs[0].state())
        if not envs[0].agents:
            return  # (the VectorEnv's copy has started its next episode)
        for i, agent in enumerate(envs[0].possible_agents):
            np.testing.assert_array_equal(batch["observation"][0, i], observations[0][agent]["observation"])
            np.testing.assert_array_equal(batch["action_mask"][0, i], observations[0][agent]["action_mask"])
        np.testing.assert_array_equal(batch["state"][0], envs[0].state())
        actions = {agent: legal_pick(obs["action_mask"], turn + i) for i, (agent, obs) in enumerate(observations[0].items())}
        results = [env.step(actions) for env in envs]
        observations = [result[0] for result in results]
        for result in results[1:]:
            assert result[1:4] == results[0][1:4], f"rewards and ends of step {turn}"
        batch, rewards, *_ = vec.step(np.array([[actions[a] for a in envs[0].possible_agents]]))
        np.testing.assert_array_equal(rewards[0], np.float32([results[0][1][a] for a in envs[0].possible_agents]))


def check_refusal(error: BaseException | None, name: str, params: dict[str, Param], flawed: tuple[str, Any] | None,
                  route: str) -> None:
    """A refused table: marlcpp.Error, naming the flawed key and what it allows (or, for a
    table whose keys each pass, naming a key the cross-check is about)."""
    assert isinstance(error, marlcpp.Error), f"{route}: {type(error).__name__}: {error}"
    message = str(error)
    if flawed:
        key, value = flawed
        param = params[key]
        assert f"scenario.{key}" in message, f"{route}: the message does not name scenario.{key}: {message}"
        assert refusal_words(param.rule, param.allowed, plain(value)) in message, f"{route}: {message}"
    else:
        assert any(key in message or key.rsplit(".", 1)[-1] in message for key in params), \
            f"{route}: a refused table's message names none of {name}'s keys: {message}"


# ---- Parameter tables -------------------------------------------------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
@bounded(15)
@given(data=st.data())
def test_parameter_tables_are_refused_naming_the_key_or_play_as_the_toml_file(name, data):
    # A few declared keys with values their checks pass, at most one with a value its check
    # refuses, written in any of Python's forms. A refusal names that key and what it allows, and
    # the same table as a TOML file (and as VectorEnv's) is refused with the same words; an
    # accepted table resolves to the values given and plays as the TOML file does.
    params = PARAMS[name]
    keys = data.draw(st.lists(st.sampled_from(sorted(params)), unique=True, min_size=1, max_size=4), label="keys")
    table = {}
    for key in keys:
        rule = params[key].rule
        drawn = valid_value(rule) if rule.kind not in ("string", "tables") else st.nothing()
        table[key] = data.draw(st.just(params[key].default) | drawn, label=key)
    flawed = None
    if data.draw(st.booleans(), label="flawed"):
        key = data.draw(st.sampled_from(keys), label="flawed key")
        table[key] = data.draw(invalid_value(params[key].rule), label=f"bad {key}")
        flawed = (key, table[key])
    given_table = {key: present(value, data.draw(st.integers(0, 2), label=f"form of {key}")) for key, value in table.items()}
    python_params, keywords = data.draw(placements(given_table), label="placement")
    run_seed = data.draw(st.integers(0, INT64[1]), label="run seed")

    env, error = outcome(lambda: marlcpp.make_env(name, run_seed=run_seed, params=python_params, **keywords))
    vec, vec_error = outcome(lambda: marlcpp.VectorEnv(name, 1, num_threads=1, run_seed=run_seed, params=python_params,
                                                       **keywords))
    with tempfile.TemporaryDirectory() as folder:
        try:
            config = toml_config(Path(folder), name, table, run_seed)
        except Unwritable:
            config = None
        from_file, file_error = outcome(lambda: marlcpp.make_env(config=config)) if config else (None, None)

    event(f"{name}: " + ("refused, a flawed key" if flawed else "refused by a cross-check" if error else "accepted"))
    if flawed or error:
        check_refusal(error, name, params, flawed, "make_env")
        assert vec is None and isinstance(vec_error, marlcpp.Error), f"VectorEnv accepted what make_env refused: {error}"
        assert after_origin(str(vec_error)) == after_origin(str(error))
        if config:
            assert from_file is None, f"the TOML file is accepted, Python's table refused: {error}"
            assert isinstance(file_error, marlcpp.Error) and after_origin(str(file_error)) == after_origin(str(error))
        return
    assert vec_error is None, f"VectorEnv refused what make_env accepted: {vec_error}"
    for key, value in table.items():
        resolved = lookup(env.scenario_params, key)
        assert resolved == plain(value), f"scenario.{key}: gave {value!r}, resolved {resolved!r}"
        if params[key].rule.kind == "real":
            assert type(resolved) is float
    assert env.run_seed == vec._batch.run_seed == run_seed
    assert file_error is None, f"the TOML file is refused, Python's table accepted: {file_error}"
    assert from_file.scenario_params == env.scenario_params and from_file.run_seed == run_seed
    assert_same_episodes([env, from_file], vec, seed=data.draw(st.integers(0, UINT64_MAX), label="episode seed"))


def levels(name: str) -> list[str]:
    """The tables of a scenario's parameters: "" ([scenario]) and each group ("users", ...)."""
    found = {""}
    for key in PARAMS[name]:
        parts = key.split(".")
        found.update(".".join(parts[:n]) for n in range(1, len(parts)))
    return sorted(found)


def names_at(name: str, level: str) -> set[str]:
    prefix = level + "." if level else ""
    return {key[len(prefix):].split(".")[0] for key in PARAMS[name] if key.startswith(prefix)}


KEY_TEXT = st.text(st.characters(exclude_characters="."), min_size=1, max_size=6)


def free_forms(key: str, params: dict, keywords: dict) -> list[tuple[dict, list[str], str]]:
    """Where `key` can still go, as (container, path of nested dicts, the key left at its end):
    each of Python's forms that does not land on an entry already there."""
    parts = key.split(".")
    forms = []
    for container in (params, keywords):
        if container is keywords and (parts[0] in RESERVED or key == "name"):
            continue
        node, walked = container, []
        for split in range(len(parts)):
            rest = ".".join(parts[split:])
            if rest not in node:
                forms.append((container, walked, rest))
            child = node.get(parts[split], {})
            if not isinstance(child, dict):
                break
            node, walked = child, walked + [parts[split]]
    return forms


def place(form: tuple[dict, list[str], str], value: Any) -> None:
    node, walked, rest = form
    for part in walked:
        node = node.setdefault(part, {})
    node[rest] = value


def allowed_list(message: str, table: str) -> set[str]:
    match = re.search(rf"allowed in \[{re.escape(table)}\]: (.*)$", message)
    assert match, f"no 'allowed in [{table}]' in {message!r}"
    return set(match[1].split(", "))


@pytest.mark.parametrize("name", SCENARIOS)
@bounded(12)
@given(data=st.data())
def test_unknown_keys_repeated_keys_and_keys_under_values_are_refused_naming_them(name, data):
    # The structure of a table: a key no declaration has (any text, in any of the scenario's
    # tables), a key given twice in two of Python's forms, a key below a value, and [scenario]
    # name, which chooses the scenario and may only repeat it. Each is refused naming the key
    # (the unknown one with the keys its table allows), by make_env and VectorEnv alike.
    params = PARAMS[name]
    simple = sorted(key for key, p in params.items() if p.rule.kind in ("int", "real", "bool", "enum"))
    extra: list[tuple[str, Any]] = []  # the flawed entries, each placed in a form of its own
    allowed_in = None  # for an unknown key: the table whose allowed keys the message lists
    flaw = data.draw(st.sampled_from(["unknown", "twice", "under a value", "name"]), label="flaw")
    event(f"flaw: {flaw}")
    if flaw == "unknown":
        level = data.draw(st.sampled_from(levels(name)), label="level")
        taken = names_at(name, level) | (RESERVED if not level else set())
        segment = data.draw(KEY_TEXT.filter(lambda s: s not in taken), label="unknown name")
        below = data.draw(st.lists(st.text("abcxyz_", min_size=1, max_size=3), max_size=2), label="below")
        path = ".".join(part for part in (level, segment) if part)
        extra.append((".".join([path, *below]), data.draw(st.integers(0, 3) | st.just({"x": 1}), label="value")))
        if unspeakable(segment):
            expected = ["the key", ascii(segment)[1:-1], "holds a"]
        else:
            expected = [f"unknown key 'scenario.{path}'"]
            allowed_in = "scenario" + ("." + level if level else "")
    elif flaw == "twice":
        key = data.draw(st.sampled_from(simple), label="key")
        extra += [(key, data.draw(valid_value(params[key].rule), label="first")),
                  (key, data.draw(valid_value(params[key].rule), label="second"))]
        expected = [f"scenario.{key} is given twice"]
    elif flaw == "under a value":
        key = data.draw(st.sampled_from(simple), label="key")
        below = data.draw(st.text("abcxyz_", min_size=1, max_size=3), label="below")
        extra += data.draw(st.permutations([(key, data.draw(valid_value(params[key].rule), label="value")),
                                            (f"{key}.{below}", 1)]), label="order")
        expected = [f"scenario.{key}"]
    else:
        chosen = data.draw(st.sampled_from([name, *SCENARIOS, "", 3, {"a": 1}, [name]]), label="name value")
        extra.append(("name", chosen))
        expected = [] if chosen == name else ["scenario.name"]
    # Beside the flaw, declared keys at their defaults (no cross-check between keys can object).
    others = [key for key in data.draw(st.lists(st.sampled_from(simple), unique=True, max_size=2), label="others")
              if not any(k == key or k.startswith(key + ".") or key.startswith(k + ".") for k, _ in extra)]
    python_params, keywords = data.draw(placements({key: params[key].default for key in others}), label="placement")
    for key, value in extra:
        forms = free_forms(key, python_params, keywords)
        assert forms, f"no form left for {key}"
        place(forms[data.draw(st.integers(0, len(forms) - 1), label=f"form of {key}")], value)

    for route, make in (("make_env", lambda: marlcpp.make_env(name, params=python_params, **keywords)),
                        ("VectorEnv", lambda: marlcpp.VectorEnv(name, 1, params=python_params, **keywords))):
        made, error = outcome(make)
        if not expected:
            assert error is None, f"{route}: {error}"
            assert made.scenario_spec["name"] == name
            continue
        assert isinstance(error, marlcpp.Error), f"{route} accepted or raised {type(error).__name__}: {error}"
        message = str(error)
        assert message.startswith(route + ": "), message
        for words in expected:
            assert words in message, f"{route}: {words!r} is not in {message!r}"
        if allowed_in:
            level = allowed_in[len("scenario."):] if "." in allowed_in else ""
            prefix = level + "." if level else ""
            assert allowed_list(message, allowed_in) == {n if prefix + n in params else n + ".*"
                                                         for n in names_at(name, level)}


# ---- Actions, one environment -----------------------------------------------------------------

class Odd:
    """An integer-like object (operator.index works): an action like any other."""

    def __init__(self, value: int):
        self.value = value

    def __index__(self) -> int:
        return self.value

    def __repr__(self) -> str:
        return f"Odd({self.value})"


def forms_of(value: int) -> list:
    """The forms of an integer action that step() takes as that integer."""
    forms = [value, np.int64(value), np.array(value), Odd(value)]
    forms += [dtype(value) for dtype in (np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32, np.uint64)
              if np.iinfo(dtype).min <= value <= np.iinfo(dtype).max]
    return forms


@st.composite
def action_flaw(draw, n: int, mask: np.ndarray):
    """One agent's bad action and what step() must say: (value, exception type, message regex)."""
    masked = np.flatnonzero(mask == 0)
    kinds = ["outside", "overflow", "not an integer"] + (["masked"] if len(masked) else [])
    kind = draw(st.sampled_from(kinds))
    if kind == "outside":
        value = draw(st.sampled_from([n, -1, 2**31, 2**31 - 1 + n, 2**32, 2**32 + int(np.flatnonzero(mask)[0]),
                                      INT64[1], INT64[0]]) | st.integers(n, INT64[1]) | st.integers(INT64[0], -1))
        return value, marlcpp.IllegalActionError, rf"action {value} is outside \[0, {n}\)$"
    if kind == "masked":
        value = int(draw(st.sampled_from(masked)))
        return draw(st.sampled_from(forms_of(value))), marlcpp.IllegalActionError, rf"action {value} is masked \(legal: "
    if kind == "overflow":
        value = draw(st.sampled_from([2**64, 2**64 + 1, INT64[0] - 1, 2**100]))
        return value, OverflowError, rf"action {value} does not fit a 64-bit integer"
    value = draw(st.sampled_from([1.0, 0.5, np.float32(1), np.float64(0), "1", None, [0], np.array([0]), b"0", True,
                                  np.True_, False, complex(1), np.array(1.0)]))
    return value, TypeError, r"action must be an integer"


class Core:
    """The scenario through the bindings' own Environment, below ParallelEnv: what C++ gives for
    the same seeds and actions, with no Python wrapper in between."""

    def __init__(self, name: str, params: dict):
        self.env = marlcpp._core.Environment(name, "", {}, dict(params), None)

    def assert_agrees(self, env: marlcpp.ParallelEnv, observations: dict, where: str) -> None:
        """`env`, and the observations it returned last, are C++'s now."""
        for i, agent in enumerate(env.possible_agents):
            np.testing.assert_array_equal(observations[agent]["observation"], self.env.observations[i], err_msg=where)
            np.testing.assert_array_equal(observations[agent]["action_mask"], self.env.masks[i], err_msg=where)
        np.testing.assert_array_equal(env.state(), self.env.state, err_msg=where)
        assert env.episode_seed == self.env.episode_seed, where

    def assert_step_agrees(self, env: marlcpp.ParallelEnv, result: tuple, where: str) -> None:
        observations, rewards, terminations, truncations, infos = result
        self.assert_agrees(env, observations, where)
        agents = env.possible_agents
        assert rewards == {a: float(self.env.rewards[i]) for i, a in enumerate(agents)}, where
        assert terminations == {a: self.env.terminated for a in agents}, where
        assert truncations == {a: self.env.truncated for a in agents}, where
        ended = self.env.terminated or self.env.truncated
        assert env.agents == ([] if ended else agents), where
        metrics = self.env.metrics()
        expected = {"episode": metrics["scalars"], "episode_series": metrics["series"]} if ended else {}
        np.testing.assert_equal(infos, {a: expected for a in agents}, err_msg=where)


@pytest.mark.parametrize("name", SCENARIOS)
@bounded(12)
@given(data=st.data())
def test_parallel_env_refuses_bad_calls_without_changing_the_episode(name, data):
    # Random call orders on a ParallelEnv: step before reset and after the end, resets with good
    # and bad seeds, legal actions in every integer form and bad ones (outside the range, beyond
    # 64 bits, masked, not integers, agents missing or unknown). The bindings' own Environment
    # receives only the accepted calls, as an int64 array: the two agree after every call.
    env = marlcpp.make_env(name, **SHORT.get(name, {}))
    core = Core(name, SHORT.get(name, {}))
    n = env.scenario_spec["num_actions"]
    observations = None
    for call in range(data.draw(st.integers(1, 25), label="calls")):
        where = f"call {call}"
        kind = data.draw(st.sampled_from(["step", "step", "step", "reset", "bad reset"]), label=where)
        event(kind if kind != "step" else "step" if env.agents else "step without an episode")
        if kind == "reset":
            seed = data.draw(st.none() | st.integers(0, UINT64_MAX) | st.just(UINT64_MAX), label="seed")
            observations, infos = env.reset(seed=seed)
            core.env.reset(seed)
            assert infos == {a: {} for a in env.possible_agents} and env.agents == env.possible_agents
        elif kind == "bad reset":
            seed = data.draw(st.sampled_from([-1, -(2**70), 2**64, 2**70, 1.5, np.float64(2), "3", True, np.True_, [1]]),
                             label="bad seed")
            with pytest.raises((ValueError, TypeError), match=r"^reset: seed"):
                env.reset(seed=seed)
        elif not env.agents:
            with pytest.raises(marlcpp.Error, match=rf"^{name}: .*call reset\(\)"):
                env.step({agent: 0 for agent in env.possible_agents})
        else:
            # A legal joint action, and maybe a flaw in one agent's entry (or in the agent set).
            actions = {agent: data.draw(st.sampled_from(np.flatnonzero(observations[agent]["action_mask"]).tolist()),
                                        label=agent) for agent in env.agents}
            for agent in env.agents:
                space = env.action_space(agent)
                space.seed(call)
                assert observations[agent]["action_mask"][space.sample()] == 1, "sample() draws a legal action"
            flaw = data.draw(st.sampled_from(["none", "none", "action", "missing", "unknown"]), label="flaw")
            event(f"step flaw: {flaw}")
            if flaw == "action":
                agent = data.draw(st.sampled_from(env.agents), label="bad agent")
                index = env.possible_agents.index(agent)
                value, error, words = data.draw(action_flaw(n, observations[agent]["action_mask"]), label="bad action")
                event(f"bad action: {error.__name__}")
                with pytest.raises(error, match=(rf"^{name}: step \d+, agent {index}: " if error is marlcpp.IllegalActionError
                                                 else rf"{agent}'s ") + words):
                    env.step({**actions, agent: value})
            elif flaw == "missing":
                agent = data.draw(st.sampled_from(env.agents), label="missing agent")
                with pytest.raises(ValueError, match=rf"missing \['{agent}'\]"):
                    env.step({a: v for a, v in actions.items() if a != agent})
            elif flaw == "unknown":
                stranger = data.draw(st.sampled_from([f"agent_{len(env.possible_agents)}", "agent", 0, None]), label="stranger")
                with pytest.raises(ValueError, match=rf"unknown \[{re.escape(repr(stranger))}\]"):
                    env.step({**actions, stranger: 0})
            # The accepted step, its actions in any integer form and the agents in any order.
            order = data.draw(st.permutations(env.agents), label="order")
            result = env.step({agent: data.draw(st.sampled_from(forms_of(actions[agent])), label=f"form {agent}")
                               for agent in order})
            core.env.step(np.array([actions[agent] for agent in env.possible_agents], np.int64))
            core.assert_step_agrees(env, result, where)
            observations = result[0]
            if not env.agents:
                event("an episode ended")
            for agent, obs in observations.items():
                assert env.observation_space(agent).contains(obs)
            assert env.state_space.contains(env.state())
        if observations is not None:  # refused or not, the env is C++'s
            core.assert_agrees(env, env._observations(), f"after {where}")


# ---- Actions and call orders, K copies --------------------------------------------------------

class Copies:
    """K ParallelEnvs with a VectorEnv's same-step auto-reset: what the single-environment API
    gives for the same seeds and actions."""

    def __init__(self, name: str, count: int, params: dict, run_seed: int | None = None):
        self.envs = [marlcpp.make_env(name, run_seed=run_seed, **params) for _ in range(count)]
        self.agents = self.envs[0].possible_agents
        self.observations: list[dict] = []

    def reset(self, seeds: list[int]) -> dict:
        self.observations = [env.reset(seed=int(seed))[0] for env, seed in zip(self.envs, seeds)]
        return self.arrays()

    def step(self, actions: np.ndarray):
        rewards, ended, finals, episodes = [], [], {}, {}
        for k, env in enumerate(self.envs):
            obs, reward, terminated, truncated, infos = env.step(dict(zip(self.agents, actions[k].tolist())))
            rewards.append([reward[a] for a in self.agents])
            ended.append(terminated["agent_0"] or truncated["agent_0"])
            if ended[-1]:
                finals[k] = self._stack(obs, env)
                episodes[k] = infos["agent_0"]
                obs, _ = env.reset()
            self.observations[k] = obs
        return self.arrays(), np.float32(rewards), np.array(ended), finals, episodes

    def arrays(self) -> dict:
        stacks = [self._stack(obs, env) for obs, env in zip(self.observations, self.envs)]
        return {key: np.stack([s[key] for s in stacks]) for key in ("observation", "action_mask", "state")}

    def _stack(self, obs: dict, env) -> dict:
        return {"observation": np.stack([obs[a]["observation"] for a in self.agents]),
                "action_mask": np.stack([obs[a]["action_mask"] for a in self.agents]), "state": env.state()}


def legal_actions(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return np.where(masks.astype(bool), rng.random(masks.shape), -1.0).argmax(axis=-1)


def assert_step_equal(vec: marlcpp.VectorEnv, result, expected, where: str) -> None:
    obs, rewards, terminated, truncated, infos = result
    want_obs, want_rewards, want_ended, finals, episodes = expected
    np.testing.assert_equal({k: np.asarray(v) for k, v in obs.items()}, want_obs, err_msg=where)
    np.testing.assert_array_equal(rewards, want_rewards, err_msg=where)
    np.testing.assert_array_equal(terminated | truncated, want_ended, err_msg=where)
    if not want_ended.any():
        assert infos == {}, where
        return
    np.testing.assert_array_equal(infos["_final_observation"], want_ended)
    for k, final in finals.items():
        for key, value in final.items():
            np.testing.assert_array_equal(infos["final_observation"][key][k], value, err_msg=f"{where}, copy {k}")
        np.testing.assert_equal({m: v[k] for m, v in infos["episode"].items()}, episodes[k]["episode"], err_msg=f"{where}, copy {k}")
        np.testing.assert_equal(vec.ended_metrics(k), {"scalars": episodes[k]["episode"], "series": episodes[k]["episode_series"]})
    for values in infos["episode"].values():
        assert np.isnan(values[~want_ended]).all(), "NaN for the copies still playing"


@st.composite
def array_flaw(draw, actions: np.ndarray, masks: np.ndarray, name: str, steps: np.ndarray):
    """A bad actions array and what step() must say: (array, exception type, message regex)."""
    copies, agents = actions.shape
    n = masks.shape[-1]
    kind = draw(st.sampled_from(["outside", "masked", "dtype", "overflow", "shape", "ragged"]))
    k, i = draw(st.integers(0, copies - 1)), draw(st.integers(0, agents - 1))
    if kind == "masked" and not (masks[k, i] == 0).any():
        kind = "outside"  # every action of this agent is legal now
    event(f"array flaw: {kind}")
    where = rf"^copy {k}: {name}: step {steps[k]}, agent {i}: "
    if kind == "masked":
        bad = actions.copy()
        bad[k, i] = draw(st.sampled_from(np.flatnonzero(masks[k, i] == 0).tolist()))
        return bad, marlcpp.IllegalActionError, where + rf"action {bad[k, i]} is masked \(legal: "
    if kind == "outside":
        value = draw(st.sampled_from([n, -1, 2**31, 2**32 + int(actions[k, i]), INT64[1], INT64[0]])
                     | st.integers(n, INT64[1]) | st.integers(INT64[0], -1))
        bad = actions.astype(np.int64)
        bad[k, i] = value
        dtype = draw(st.sampled_from([d for d in (np.int8, np.int16, np.int32, np.int64)
                                      if np.iinfo(d).min <= value <= np.iinfo(d).max]))
        return bad.astype(dtype), marlcpp.IllegalActionError, where + rf"action {value} is outside \[0, {n}\)$"
    if kind == "dtype":
        dtype = draw(st.sampled_from([np.float64, np.float32, np.float16, bool, np.complex64, object, str]))
        bad = actions.astype(dtype)
        if dtype is object:
            bad[k, i] = 2**70
        return bad, TypeError, r"actions must be integers"
    if kind == "overflow":
        bad = actions.astype(np.uint64)
        bad[k, i] = draw(st.integers(2**63, UINT64_MAX))
        return bad, OverflowError, rf"action {bad[k, i]} does not fit a 64-bit integer"
    if kind == "ragged":
        bad = actions.tolist()
        bad[k] = bad[k][:-1] if agents > 1 else bad[k] + [0]
        return bad, ValueError, r"shaped \(num_envs, agents\)"
    shapes = {(copies, agents + 1), (copies + 1, agents), (copies * agents,), (copies, agents, 1), (), (agents, copies),
              (0, agents)} - {(copies, agents)}
    shape = draw(st.sampled_from(sorted(shapes)))
    bad = np.resize(actions, shape) if shape else np.int64(actions.flat[0])
    return bad, marlcpp.Error, rf"^{name}: step takes actions shaped \(num_envs, agents\) = \({copies}, {agents}\)$"


def forms_of_array(actions: np.ndarray) -> list:
    """The forms of an actions array that step() takes as those integers."""
    flipped = np.ascontiguousarray(actions[::-1])[::-1]  # negative strides
    spaced = np.repeat(actions, 2, axis=1)[:, ::2]  # not contiguous
    forms = [actions, actions.tolist(), tuple(map(tuple, actions.tolist())), np.asfortranarray(actions), flipped, spaced]
    forms += [actions.astype(d) for d in (np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32, np.uint64)
              if np.iinfo(d).max >= actions.max()]
    return forms


@pytest.mark.parametrize("name", SCENARIOS)
@bounded(8)
@given(data=st.data())
def test_vector_env_refuses_bad_action_arrays_and_otherwise_equals_parallel_envs(name, data):
    # Random action arrays: legal ones in every integer form a caller may pass (dtypes, lists,
    # Fortran order, strides) give what K ParallelEnvs give for the same actions; bad ones (a
    # value outside the range or masked, a float or object array, uint64 beyond int64, a wrong
    # shape) are refused naming the copy and the agent, and change no copy.
    copies = data.draw(st.integers(1, 34), label="copies")
    vec = marlcpp.VectorEnv(name, copies, num_threads=data.draw(st.integers(1, 3), label="threads"),
                            copy=data.draw(st.booleans(), label="copy"), **SHORT.get(name, {}))
    reference = Copies(name, copies, SHORT.get(name, {}))
    seed = data.draw(st.integers(0, 2**32), label="seed")
    obs, _ = vec.reset(seed=seed)
    np.testing.assert_equal({k: np.asarray(v) for k, v in obs.items()}, reference.reset([seed + k for k in range(copies)]))
    rng = np.random.default_rng(seed)
    for step in range(data.draw(st.integers(1, 10), label="steps")):
        masks = np.array(obs["action_mask"])
        actions = legal_actions(masks, rng)
        if data.draw(st.booleans(), label=f"flaw at {step}"):
            before = vec.episode_steps
            bad, error, words = data.draw(array_flaw(actions, masks, name, before), label="bad actions")
            with pytest.raises(error, match=words):
                vec.step(bad)
            np.testing.assert_array_equal(vec.episode_steps, before, err_msg="a refused step moved a copy")
            np.testing.assert_array_equal(vec._views["action_mask"], masks, err_msg="a refused step changed the masks")
        result = vec.step(data.draw(st.sampled_from(forms_of_array(actions)), label="form"))
        expected = reference.step(actions)
        if expected[2].any():
            event("a copy's episode ended")
        assert_step_equal(vec, result, expected, f"step {step}")
        obs = result[0]
        np.testing.assert_array_equal(vec.episode_seeds, [env.episode_seed for env in reference.envs])


@pytest.mark.parametrize("name", SCENARIOS)
@bounded(8)
@given(data=st.data())
def test_vector_env_call_orders_are_refused_or_follow_the_seed_rule(name, data):
    # Random call orders: step before the first reset, resets with an int, a list or an array of
    # seeds or none, and bad seeds (negative, beyond 64 bits, floats, strings, bools, the wrong
    # count). Refused calls change nothing: copy k then plays what a ParallelEnv reset with copy
    # k's seed plays, seeds following VectorEnv's rule over the accepted resets alone.
    copies = data.draw(st.integers(1, 20), label="copies")
    run_seed = data.draw(st.integers(0, INT64[1]), label="run seed")
    vec = marlcpp.VectorEnv(name, copies, num_threads=data.draw(st.integers(1, 2), label="threads"), run_seed=run_seed,
                            **SHORT.get(name, {}))
    reference = Copies(name, copies, SHORT.get(name, {}), run_seed)  # uavbs's layout is the run seed's
    accepted_resets = 0
    obs = None
    rng = np.random.default_rng(run_seed)
    agents = vec.num_agents
    for call in range(data.draw(st.integers(1, 12), label="calls")):
        kind = data.draw(st.sampled_from(["step", "step", "reset", "bad reset"]), label=f"call {call}")
        event(kind if kind != "step" else "step" if obs is not None else "step before any reset")
        if kind == "reset":
            form = data.draw(st.sampled_from(["none", "int", "numpy int", "list", "array"]), label="seed form")
            if form == "none":
                seeds = [(run_seed if accepted_resets == 0 else marlcpp._core.derive_seed(run_seed, accepted_resets)) + k
                         for k in range(copies)]
                argument = None
            elif form in ("int", "numpy int"):
                first = data.draw(st.integers(0, UINT64_MAX - copies + 1), label="seed")
                seeds = [first + k for k in range(copies)]
                argument = first if form == "int" else data.draw(st.sampled_from([np.uint64(first), np.array(first, np.uint64)]))
            else:
                seeds = data.draw(st.lists(st.integers(0, UINT64_MAX), min_size=copies, max_size=copies), label="seeds")
                argument = seeds if form == "list" else np.array(seeds, dtype=np.uint64)
            if any(seed > UINT64_MAX for seed in seeds):  # a derived seed + k past 2^64: refused like any
                with pytest.raises(ValueError, match=r"^reset: .*seed"):
                    vec.reset(seed=argument)
                continue
            obs, infos = vec.reset(seed=argument)
            accepted_resets += 1
            assert infos == {}
            np.testing.assert_equal({k: np.asarray(v) for k, v in obs.items()}, reference.reset(seeds))
            np.testing.assert_array_equal(vec.episode_seeds, np.array(seeds, dtype=np.uint64))
        elif kind == "bad reset":
            bad = data.draw(st.sampled_from([
                -1, 2**64, UINT64_MAX - copies + 2, 1.5, "7", True, np.float64(3), [1.5] * copies, ["1"] * copies,
                [True] * copies, [0] * (copies + 1), [0] * (copies - 1), [-1] * copies, [2**64] * copies,
                np.full(copies, 1.0), np.array(1.5), None if copies > 1 else [[1]]]), label="bad seed")
            if bad is None:
                bad = [1, [2]] + [3] * (copies - 2)
            with pytest.raises((ValueError, TypeError), match=r"^reset: .*seed"):
                vec.reset(seed=bad)
        elif obs is None:
            with pytest.raises(marlcpp.Error, match=r"call reset\(\) first"):
                vec.step(np.zeros((copies, agents), np.int64))
        else:
            actions = legal_actions(np.array(obs["action_mask"]), rng)
            result = vec.step(actions)
            assert_step_equal(vec, result, reference.step(actions), f"call {call}")
            obs = result[0]
        if obs is not None:
            np.testing.assert_array_equal(vec.episode_seeds, [env.episode_seed for env in reference.envs])


# ---- Threads ----------------------------------------------------------------------------------

def run_alone(name: str, copies: int, threads: int, seed: int, steps: int, start: threading.Barrier | None = None):
    """The observations and rewards of one VectorEnv stepped `steps` times with legal actions."""
    vec = marlcpp.VectorEnv(name, copies, num_threads=threads, **SHORT.get(name, {}))
    obs, _ = vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs["observation"]]
    if start:
        start.wait()
    for _ in range(steps):
        obs, rewards, terminated, truncated, _ = vec.step(legal_actions(obs["action_mask"], rng))
        out += [obs["observation"], rewards, terminated | truncated]
    return out


@bounded(6)
@given(name=st.sampled_from(SCENARIOS), copies=st.integers(1, 40), threads=st.integers(1, 3),
       seeds=st.tuples(st.integers(0, 2**32), st.integers(0, 2**32)), steps=st.integers(1, 30))
def test_two_vector_envs_in_two_threads_equal_each_alone(name, copies, threads, seeds, steps):
    # step() releases the GIL: two VectorEnvs stepped from two Python threads at once give what
    # each gives alone.
    results: list = [None, None]
    start = threading.Barrier(2)

    def work(slot: int) -> None:
        results[slot] = run_alone(name, copies, threads, seeds[slot], steps, start)

    workers = [threading.Thread(target=work, args=(slot,)) for slot in (0, 1)]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    for slot in (0, 1):
        np.testing.assert_equal(results[slot], run_alone(name, copies, threads, seeds[slot], steps))


SHARED_CHILD = textwrap.dedent("""
    import json, sys, threading
    import numpy as np
    import marlcpp

    case = json.loads(sys.argv[1])

    def make():
        return marlcpp.VectorEnv(case["name"], case["copies"], num_threads=case["threads"], copy=case["copy"],
                                 **case["params"])

    def legal(masks, rng):
        return np.where(masks.astype(bool), rng.random(masks.shape), -1.0).argmax(axis=-1)

    vec = make()
    first, _ = vec.reset(seed=case["seed"])
    start = threading.Barrier(case["callers"])

    def caller(index):
        rng = np.random.default_rng(index)
        masks = np.array(first["action_mask"])
        start.wait()
        for _ in range(case["steps"]):
            try:
                obs, _, _, _, infos = vec.step(legal(masks, rng))
                masks = np.array(obs["action_mask"])
            except marlcpp.IllegalActionError:  # another caller moved the episodes on: new masks
                masks = np.array(vec._views["action_mask"])
            k = int(rng.integers(vec.num_envs))
            vec.ended_metrics(k), vec.trace_record(k), vec.episode_seeds, vec.episode_steps

    callers = [threading.Thread(target=caller, args=(i,)) for i in range(case["callers"])]
    for thread in callers:
        thread.start()
    for thread in callers:
        thread.join()
    # Whatever the callers did, the next episodes are a fresh VectorEnv's.
    fresh = make()
    a, _ = vec.reset(seed=case["seed"] + 1)
    b, _ = fresh.reset(seed=case["seed"] + 1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        np.testing.assert_array_equal(a["observation"], b["observation"])
        actions = legal(np.array(a["action_mask"]), rng)
        a, ra, *_ = vec.step(actions)
        b, rb, *_ = fresh.step(actions)
        np.testing.assert_array_equal(ra, rb)
    print("shared VectorEnv ok")
""")


def run_child(code: str, argument: str, timeout: float) -> subprocess.CompletedProcess:
    try:
        child = subprocess.run([sys.executable, "-c", code, argument], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the child hung (over {timeout} s) on {argument}")
    assert child.returncode >= 0, f"the interpreter was killed by signal {-child.returncode} on {argument}\n{child.stderr[-3000:]}"
    assert child.returncode == 0, f"{argument}\n{child.stderr[-3000:]}"
    return child


# Episodes that end at almost every step: each end rewrites the ended episode's metrics, which
# another thread may be reading.
ENDING_OFTEN = {"matrix_game": {}, "chain_maxbias": {}, "cartpole": {"max_steps": 2}, "spread": {"max_steps": 2}}


@bounded(6)
@given(name=st.sampled_from(sorted(ENDING_OFTEN)), copies=st.integers(32, 48), copy=st.booleans(),
       callers=st.integers(2, 3), seed=st.integers(0, 1000))
def test_one_vector_env_shared_by_python_threads_never_crashes(name, copies, copy, callers, seed):
    # One VectorEnv (two C++ threads) stepped from several Python threads at once, the GIL
    # released in C++, its ended episodes' metrics and trace records read in between: each call
    # is served or refused with marl's message (masks moved on by another thread), the
    # interpreter survives, and the next episodes are a fresh VectorEnv's. In a subprocess: a
    # crash must fail this test only. (Before the calls took turns, this crashed in most runs.)
    case = {"name": name, "copies": copies, "threads": 2, "copy": copy, "callers": callers, "seed": seed,
            "params": ENDING_OFTEN[name], "steps": 1000}
    child = run_child(SHARED_CHILD, json.dumps(case), timeout=120)
    assert "shared VectorEnv ok" in child.stdout


# ---- Extreme values, in a subprocess ------------------------------------------------------------

EXTREME_CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    import marlcpp

    def single(name, params):
        env = marlcpp.make_env(name, params=params)
        obs, _ = env.reset(seed=1)
        for turn in range(3):
            if not env.agents:
                break
            obs, *_ = env.step({a: int(np.flatnonzero(o["action_mask"])[-1]) for a, o in obs.items()})

    def batched(name, params):
        vec = marlcpp.VectorEnv(name, 2, num_threads=2, params=params)
        obs, _ = vec.reset(seed=1)
        for turn in range(3):
            obs, *_ = vec.step(np.where(obs["action_mask"] == 1, 1, 0).argmax(axis=-1))

    for name, params in json.loads(sys.argv[1]):
        row = {}
        for route, play in (("make_env", single), ("VectorEnv", batched)):
            try:
                play(name, params)
                row[route] = None
            except Exception as error:
                row[route] = [type(error).__name__, str(error)]
        print(json.dumps(row), flush=True)
""")

EXTREME_REALS = [0.0, -0.0, 5e-324, 1e-300, 1e300, 1.7976931348623157e308, -1.7976931348623157e308]


def extreme_value(rule: Rule) -> st.SearchStrategy:
    if rule.kind == "int":
        ends = [int(bound) for bound in (rule.low, rule.high) if bound is not None]
        return st.sampled_from(ends + [e + d for e in ends for d in (-1, 1)] + list(INT64))
    if rule.kind == "real":
        ends = [bound for bound in (rule.low, rule.high) if bound is not None]
        return st.sampled_from(EXTREME_REALS + ends + [math.nextafter(e, d) for e in ends for d in (-math.inf, math.inf)])
    return st.lists(extreme_value(rule.item), min_size=rule.length or 1, max_size=rule.length or 2)


def numeric(param: Param) -> bool:
    rule = param.rule
    while rule.kind == "array":
        rule = rule.item
    return rule.kind in ("int", "real")


@bounded(6)
@given(name=st.sampled_from(SCENARIOS), data=st.data())
def test_extreme_parameter_values_never_crash_and_are_refused_naming_the_key(name, data):
    # The ends of every numeric range, the next values past them, int64's ends, subnormal and
    # huge reals: each table is built, reset and stepped (alone and as a 2-copy, 2-thread
    # VectorEnv) in a subprocess, which must survive; a refusal names the key as above.
    params = PARAMS[name]
    candidates = sorted(key for key, param in params.items() if numeric(param))
    tables = []
    for _ in range(8):
        keys = data.draw(st.lists(st.sampled_from(candidates), min_size=1, max_size=2, unique=True), label="keys")
        tables.append({key: data.draw(extreme_value(params[key].rule), label=key) for key in keys})
    child = run_child(EXTREME_CHILD, json.dumps([[name, table] for table in tables]), timeout=120)
    rows = [json.loads(line) for line in child.stdout.splitlines()]
    assert len(rows) == len(tables)
    for table, row in zip(tables, rows):
        bad = [key for key, value in table.items() if not conforms(params[key].rule, value)]
        single, batched = row["make_env"], row["VectorEnv"]
        assert (single is None) == (batched is None), f"{table}: make_env gave {single}, VectorEnv {batched}"
        if single is None:
            assert not bad, f"{table}: accepted, though {bad} are outside what is allowed"
            continue
        assert after_origin(single[1]) == after_origin(batched[1]), f"{table}: {single} against {batched}"
        kind, message = single
        assert kind == "Error", f"{table}: {kind}: {message}"
        flawed = next(((key, table[key]) for key in bad if f"scenario.{key}" in message), None) if bad else None
        assert bad == [] or flawed, f"{table}: the message names none of {bad}: {message}"
        check_refusal(marlcpp.Error(message), name, params, flawed, f"{table}")
