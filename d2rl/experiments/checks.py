"""Strict readers for the values of an experiment file: each names the file and key it failed on.

YAML's safe loader (data only, no code) that also refuses a repeated key, and one small check per
value type (mapping with known keys, string, integer with a minimum, list, seeds, env spec, hyperparameters).
"""

from __future__ import annotations

from typing import Any

import yaml

from d2rl.config import ConfigError


class StrictLoader(yaml.SafeLoader):
    """YAML's safe loader (plain data only, never Python objects or code) that also refuses a key given twice:
    plain YAML keeps the last one silently, so `steps: 100` then `steps: 5` would hide a typo."""

    def construct_mapping(self, node, deep=False):
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: the base loader reports it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (each key may appear once)", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def fail(where: str, msg: str) -> ConfigError:
    return ConfigError(f"{where}: {msg}")


def check_keys(d: Any, where: str, allowed, required=()) -> dict:
    if not isinstance(d, dict):
        raise fail(where, f"expected a mapping with keys {', '.join(allowed)}, got {type(d).__name__}")
    unknown = sorted(str(k) for k in d if k not in allowed)
    if unknown:
        raise fail(where, f"unknown key(s) {unknown}; valid keys: {', '.join(allowed)}")
    absent = [k for k in required if k not in d]
    if absent:
        raise fail(where, f"missing key(s) {absent}; required: {', '.join(required)}")
    return d


def read_str(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise fail(where, f"expected a non-empty string, got {v!r}")
    return v


def read_int(v: Any, where: str, minimum: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise fail(where, f"expected an integer >= {minimum}, got {v!r}")
    if v < minimum:
        raise fail(where, f"must be >= {minimum}, got {v}")
    return v


def read_list(v: Any, where: str, nonempty: bool = True) -> list:
    if not isinstance(v, list) or (nonempty and not v):
        raise fail(where, f"expected a {'non-empty ' if nonempty else ''}list, got {v!r}")
    return v


def check_seeds(seeds: Any, where: str) -> list[int]:
    seeds = read_list(seeds, where)
    out = [read_int(s, f"{where}[{i}]", minimum=0) for i, s in enumerate(seeds)]
    if len(set(out)) != len(out):
        raise fail(where, f"duplicate seeds in {out}; each seed may appear once")
    return out


def check_env(spec: Any, where: str) -> str:
    spec = read_str(spec, where)
    family, _, ident = spec.partition(":")
    if not family or not ident:
        raise fail(where, f"environment spec {spec!r} must be `<family>:<id>`, e.g. gym:Ant-v5, dmc:cheetah-run")
    return spec


def hp_values(d: Any, where: str) -> dict:
    if not isinstance(d, dict) or not d:
        raise fail(where, f"expected a non-empty mapping of hyperparameter names to values, got {d!r}")
    for k, v in d.items():
        if not isinstance(k, str):
            raise fail(where, f"hyperparameter names must be strings, got {k!r}")
        if isinstance(v, str) and _numeric(v):
            raise fail(
                f"{where}.{k}",
                f"expected a number, got the string {v!r} (YAML reads 3e-4 as a string: write 3.0e-4)",
            )
        if not isinstance(v, (int, float, bool, str)):  # a name (optimizer: adamw) is checked by the algorithm
            raise fail(f"{where}.{k}", f"expected a number, boolean or name, got {v!r}")
    return dict(d)


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
