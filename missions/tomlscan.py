"""Line numbers for TOML keys: ``tomllib`` parses but reports no positions, so this scans.

``key_lines(text)`` maps each key path in a document (``("phases", 1, "items", 2,
"depth_m")``: table names, array indices and keys, as the parsed dict is indexed) to the line
it starts on (1-based). It is a light scan, run only on text that ``tomllib`` has already
accepted, so it never judges the syntax, only follows it:

- comments and all four kinds of string are skipped (so a ``#``, ``[`` or ``=`` inside a
  string is not mistaken for structure);
- ``[table]`` and ``[[array.of.tables]]`` headers set the current table; each ``[[x]]``
  counts its occurrences, and a later header through ``x`` (``[x.sub]``, ``[[x.items]]``)
  goes into its last element, as TOML says;
- ``key = value`` records the key's line (dotted keys record each prefix); a value that is
  an array records the line each element starts on, and an inline table records its keys,
  to any depth.

Values themselves are not interpreted (``tomllib`` already has them). If the scan meets
something it does not follow, it stops and returns what it found: a problem then shows the
nearest enclosing key's line, or no line, never a wrong one from guessing past the confusion.

``scan(text, max_depth)`` is the same walk with a bound: arrays and inline tables nested
deeper than ``max_depth`` stop it and say where (the path and line). It runs before
``tomllib`` does, which recurses on nesting and would exhaust the stack on a deep enough
document; the scan itself never recurses deeper than the bound.
"""

from __future__ import annotations

import bisect
import re

__all__ = ["DEFAULT_MAX_DEPTH", "PathKey", "key_lines", "line_for", "scan"]

PathKey = tuple[str | int, ...]

_BARE = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPE = re.compile(r"\\.", re.DOTALL)


DEFAULT_MAX_DEPTH = 64  # key_lines' own bound: far below the interpreter's recursion limit


class _ScanStopError(Exception):
    """The scanner met something it does not follow."""


class _TooDeepError(Exception):
    """Arrays and inline tables nest deeper than the scan's bound, at ``path``."""

    def __init__(self, path: PathKey, pos: int) -> None:
        super().__init__(path)
        self.path = path
        self.pos = pos


class _Scanner:
    def __init__(self, text: str, max_depth: int = DEFAULT_MAX_DEPTH) -> None:
        self.s = text
        self.max_depth = max_depth
        self.depth = 0
        self.i = 0
        self.n = len(text)
        self.starts = [0] + [m.end() for m in re.finditer(r"\n", text)]
        self.lines: dict[PathKey, int] = {}
        self.aot: dict[PathKey, int] = {}  # array-of-tables path -> elements so far

    # -- positions -------------------------------------------------------------------------

    def line(self, pos: int | None = None) -> int:
        return bisect.bisect_right(self.starts, self.i if pos is None else pos)

    def record(self, path: PathKey, pos: int) -> None:
        self.lines.setdefault(path, self.line(pos))

    def peek(self, k: int = 0) -> str:
        j = self.i + k
        return self.s[j] if j < self.n else ""

    # -- whitespace, comments, strings ----------------------------------------------------

    def skip_ws(self, newlines: bool) -> None:
        while self.i < self.n:
            c = self.s[self.i]
            if c in " \t\r" or (newlines and c == "\n"):
                self.i += 1
            elif c == "#":
                end = self.s.find("\n", self.i)
                self.i = self.n if end < 0 else end
            else:
                return

    def string(self) -> str:
        """Consume a string at ``i``; return its text (escapes left as written: keys with
        escapes are rare and only need to match themselves)."""
        s = self.s
        for quote in ('"""', "'''"):
            if s.startswith(quote, self.i):
                j = self.i + 3
                while True:
                    k = s.find(quote, j)
                    if k < 0:
                        raise _ScanStopError
                    if quote == '"""' and _odd_backslashes(s, k):
                        j = k + 1
                        continue
                    end = k + 3
                    while end < self.n and s[end] == quote[0] and end - k < 5:
                        end += 1  # up to two quotes may end the content
                    body = s[self.i + 3 : end - 3]
                    self.i = end
                    return body
        q = s[self.i]
        j = self.i + 1
        while j < self.n:
            c = s[j]
            if q == '"' and c == "\\":
                j += 2
                continue
            if c == q:
                body = s[self.i + 1 : j]
                self.i = j + 1
                return _unescape(body) if q == '"' else body
            if c == "\n":
                raise _ScanStopError
            j += 1
        raise _ScanStopError

    # -- keys -------------------------------------------------------------------------------

    def key(self) -> list[tuple[str, int]]:
        """A dotted key at ``i``: its parts and where each starts."""
        parts: list[tuple[str, int]] = []
        while True:
            self.skip_ws(newlines=False)
            pos = self.i
            c = self.peek()
            if c in ('"', "'"):
                parts.append((self.string(), pos))
            else:
                m = _BARE.match(self.s, self.i)
                if m is None:
                    raise _ScanStopError
                parts.append((m.group(0), pos))
                self.i = m.end()
            self.skip_ws(newlines=False)
            if self.peek() != ".":
                return parts
            self.i += 1

    # -- values -----------------------------------------------------------------------------

    def value(self, path: PathKey) -> None:
        c = self.peek()
        if c in ('"', "'"):
            self.string()
        elif c == "[":
            self.array(path)
        elif c == "{":
            self.inline_table(path)
        else:
            # a number, boolean or date: up to the next delimiter
            while self.i < self.n and self.s[self.i] not in ",]}#\n":
                self.i += 1

    def nest(self, path: PathKey) -> None:
        """One level deeper (an array or inline table at ``path`` opens)."""
        self.depth += 1
        if self.depth > self.max_depth:
            raise _TooDeepError(path, self.i)

    def array(self, path: PathKey) -> None:
        self.nest(path)
        self.i += 1  # [
        index = 0
        while True:
            self.skip_ws(newlines=True)
            c = self.peek()
            if c == "]":
                self.i += 1
                self.depth -= 1
                return
            if c == "":
                raise _ScanStopError
            self.record((*path, index), self.i)
            self.value((*path, index))
            index += 1
            self.skip_ws(newlines=True)
            if self.peek() == ",":
                self.i += 1
            elif self.peek() != "]":
                raise _ScanStopError

    def inline_table(self, path: PathKey) -> None:
        self.nest(path)
        self.i += 1  # {
        while True:
            self.skip_ws(newlines=True)
            if self.peek() == "}":
                self.i += 1
                self.depth -= 1
                return
            self.keyval(path)
            self.skip_ws(newlines=True)
            if self.peek() == ",":
                self.i += 1
            elif self.peek() != "}":
                raise _ScanStopError

    def keyval(self, table: PathKey) -> None:
        parts = self.key()
        path = table
        for name, pos in parts:
            path = (*path, name)
            self.record(path, pos)
        self.skip_ws(newlines=False)
        if self.peek() != "=":
            raise _ScanStopError
        self.i += 1
        self.skip_ws(newlines=False)
        self.value(path)

    # -- headers ----------------------------------------------------------------------------

    def header(self) -> PathKey:
        start = self.i
        is_array = self.s.startswith("[[", self.i)
        self.i += 2 if is_array else 1
        parts = self.key()
        self.skip_ws(newlines=False)
        close = "]]" if is_array else "]"
        if not self.s.startswith(close, self.i):
            raise _ScanStopError
        self.i += len(close)
        path: PathKey = ()
        for k, (name, pos) in enumerate(parts):
            path = (*path, name)
            last = k == len(parts) - 1
            if last and is_array:
                index = self.aot.get(path, 0)
                self.aot[path] = index + 1
                self.record(path, pos)
                path = (*path, index)
            elif path in self.aot:
                path = (*path, self.aot[path] - 1)  # into the latest element
            self.record(path, start if last else pos)
        return path

    # -- document ---------------------------------------------------------------------------

    def document(self) -> None:
        table: PathKey = ()
        while True:
            self.skip_ws(newlines=True)
            if self.i >= self.n:
                return
            if self.peek() == "[":
                table = self.header()
            else:
                self.keyval(table)
            self.skip_ws(newlines=False)
            if self.i < self.n and self.peek() != "\n":
                raise _ScanStopError


def _odd_backslashes(s: str, k: int) -> bool:
    count = 0
    while k - 1 - count >= 0 and s[k - 1 - count] == "\\":
        count += 1
    return count % 2 == 1


def _unescape(body: str) -> str:
    simple = {"\\\\": "\\", '\\"': '"', "\\n": "\n", "\\t": "\t", "\\b": "\b", "\\f": "\f",
              "\\r": "\r"}
    return _ESCAPE.sub(lambda m: simple.get(m.group(0), m.group(0)), body)


def scan(text: str, max_depth: int = DEFAULT_MAX_DEPTH
         ) -> tuple[dict[PathKey, int], tuple[PathKey, int] | None]:
    """``key_lines`` and, if arrays and inline tables nest deeper than ``max_depth``, the path
    and line where they first do (the scan stops there)."""
    scanner = _Scanner(text, max_depth)
    try:
        scanner.document()
    except (_ScanStopError, IndexError):
        pass  # on confusion, keep what was found before it
    except _TooDeepError as exc:
        return scanner.lines, (exc.path, scanner.line(exc.pos))
    return scanner.lines, None


def key_lines(text: str) -> dict[PathKey, int]:
    """Map each key path of a TOML document to its line (1-based); see the module docstring."""
    return scan(text)[0]


def line_for(lines: dict[PathKey, int], path: PathKey) -> int | None:
    """The line of ``path``, or of its nearest recorded ancestor; None if none is known."""
    for end in range(len(path), 0, -1):
        line = lines.get(path[:end])
        if line is not None:
            return line
    return None
