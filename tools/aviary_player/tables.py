"""Strict reading of TOML files and tables: unknown keys rejected, typed values checked, every
error a BadInput naming the file and the key."""
import difflib
import math
import tomllib

from .errors import BadInput

REQUIRED = object()


class Table:
    """One TOML table read strictly: `only` rejects unknown keys, typed getters check values."""

    def __init__(self, path, where, data):
        self.path, self.where, self.data = path, where, data
        if not isinstance(data, dict):
            self.fail("", f"must be a table, got {data!r}")

    def fail(self, key, reason):
        name = f"{self.where}{key}" if key else self.where.rstrip(": ")
        raise BadInput(f"{self.path}: {name}: {reason}" if name else f"{self.path}: {reason}")

    def get(self, key, default=REQUIRED):
        if key in self.data:
            return self.data[key]
        if default is REQUIRED:
            self.fail(key, "missing (required)")
        return default

    def number(self, key, default=REQUIRED, lo=None, hi=None, lo_open=False):
        v = self.get(key, default)
        if not is_number(v):
            self.fail(key, f"must be a number, got {v!r}")
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            self.fail(key, f"must be <= {hi:g}, got {v:g}")
        return v

    def integer(self, key, default=REQUIRED, lo=None, hi=None):
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, f"must be an integer, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.fail(key, f"must be in {lo}..{hi}, got {v}")
        return v

    def vec3(self, key, default=REQUIRED):
        v = self.get(key, default)
        if not (isinstance(v, list) and len(v) == 3 and all(is_number(x) for x in v)):
            self.fail(key, f"must be an array of 3 finite numbers [x, y, z], got {v!r}")
        return tuple(float(x) for x in v)

    def choice(self, key, choices, default=REQUIRED):
        v = self.get(key, default)
        if v not in choices:
            self.fail(key, f"must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
        return v

    def string(self, key, default=REQUIRED):
        v = self.get(key, default)
        if not isinstance(v, str):
            self.fail(key, f"must be a string, got {v!r}")
        return v

    def boolean(self, key, default=REQUIRED):
        v = self.get(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"must be true or false, got {v!r}")
        return v

    def only(self, allowed):
        """Rejects keys outside `allowed` before any value is read (a typo is named as such)."""
        unknown = sorted(set(self.data) - set(allowed))
        if unknown:
            near = difflib.get_close_matches(unknown[0], allowed, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            self.fail(unknown[0], f"unknown key ({hint}allowed: {', '.join(sorted(allowed))})")


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def load_toml(path, what):
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise BadInput(f"{path}: no such {what}") from None
    except OSError as e:
        raise BadInput(f"{path}: cannot read the {what}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"{path}: not valid TOML: {e}") from None
