"""What the readers share: tokens and numbers parsed with their positions, and the checks every
format applies to what it read (finite coordinates, face arity, index range, fans, welding)."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from graspkit.arrays import unique_rows
from graspkit.errors import GraspkitError

Arrays = tuple[np.ndarray, np.ndarray]
Where = Callable[[int], str]

_SPACE = np.zeros(256, dtype=bool)
_SPACE[[9, 10, 11, 12, 13, 32]] = True  # exactly the bytes that bytes.split() splits on
_CONTROL = bytes([*range(0, 9), *range(14, 32), 127])  # bytes no text mesh contains


# ----------------------------------------------------------------------------------------------
# Text helpers shared by the ASCII readers


def _unix_lines(data: bytes) -> bytes:
    """\\r\\n and lone \\r line endings as \\n, so that line numbers are those an editor shows."""
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return data


def _strip_comments(text: bytes) -> bytes:
    """Text with '#' comments blanked to the end of their line (line numbers unchanged)."""
    return re.sub(rb"#[^\n]*", b"", text) if b"#" in text else text


@dataclass
class _Tokens:
    """The whitespace-separated words of a text, how many sit on each line and where each line's words start.

    Built with vectorised byte operations so that the readers index words instead of looping over lines.
    """

    words: list[bytes]
    count: np.ndarray  # words on each line (0-based line index)
    first: np.ndarray  # index in `words` of each line's first word

    @classmethod
    def of(cls, text: bytes) -> _Tokens:
        raw = np.frombuffer(text, dtype=np.uint8)
        space = _SPACE[raw]
        start = ~space
        start[1:] &= space[:-1]
        lines = np.concatenate([[0], np.flatnonzero(raw == 10) + 1])
        count = np.zeros(len(lines), dtype=np.int64)
        inside = lines < len(raw)  # only a final line after a last newline can be empty of bytes
        count[inside] = np.add.reduceat(start.view(np.uint8), lines[inside], dtype=np.int64)
        return cls(text.split(), count, np.cumsum(count) - count)

    def line(self, k: int) -> int:
        """The (0-based) line of word k."""
        return int(np.searchsorted(self.first, k, side="right")) - 1

    def nonempty(self) -> np.ndarray:
        """Indices of the lines that hold at least one word."""
        return np.flatnonzero(self.count > 0)

    def take(self, index: np.ndarray) -> list[bytes]:
        """The words at the given indices."""
        words = self.words
        return [words[i] for i in index.tolist()]

    def rest(self, lines: np.ndarray) -> list[bytes]:
        """The words of `lines` after each line's first word, in order."""
        count = self.count[lines]
        if len(lines) and (count == count[0]).all():
            a, b = int(self.first[lines[0]]), int(self.first[lines[-1]] + count[-1])
            if b - a == count[0] * len(lines):  # one block of equal lines: slice, drop every line's first word
                block = self.words[a:b]
                del block[:: int(count[0])]
                return block
        return self.take(_ranges(self.first[lines] + 1, count - 1))

    def span(self, lines: np.ndarray) -> tuple[list[bytes], np.ndarray]:
        """All words of consecutive non-empty `lines`, and the offset of each line's first word among them."""
        if not len(lines):
            return [], np.zeros(0, dtype=np.int64)
        a = int(self.first[lines[0]])
        b = int(self.first[lines[-1]] + self.count[lines[-1]])
        return self.words[a:b], self.first[lines] - a


def _show(word: bytes) -> str:
    """A word for an error message: quoted, escaped, at most 24 characters."""
    text = word[:24].decode("latin-1")
    return repr(text + ("..." if len(word) > 24 else ""))


def _numbers(words: list[bytes], kind: type, where: Where, source: str) -> np.ndarray:
    """`words` as float64 (kind float) or int64 (kind int); GraspkitError naming the first bad word via `where`."""
    if kind is int:
        out = _decimal(b" ".join(words), len(words))
        if out is not None:
            return out
    else:
        try:
            out = np.fromiter(map(float, words), dtype=np.float64, count=len(words))
            if b"_" not in b"".join(words):  # Python accepts 1_000; no mesh format does
                return out
        except ValueError:
            pass
    values = []
    for k, word in enumerate(words):  # the slow path: find the bad word, or convert what numpy could not
        try:
            value = kind(word)
        except ValueError:
            value = None
        if value is None or b"_" in word:
            raise GraspkitError(
                source, f"{where(k)}: {_show(word)} is not {'an integer' if kind is int else 'a number'}"
            )
        if kind is int and not -(2**63) <= value < 2**63:
            raise GraspkitError(source, f"{where(k)}: {_show(word)} is too large")
        values.append(value)
    return np.array(values, dtype=np.float64 if kind is float else np.int64)


_DECIMAL = np.full(256, 13, dtype=np.uint8)  # byte -> digit value, 10 '+', 11 '-', 12 space, 13 anything else
_DECIMAL[48:58] = np.arange(10)
_DECIMAL[[43, 45, 32]] = [10, 11, 12]
_POWERS = 10 ** np.arange(18, dtype=np.int64)


def _decimal(text: bytes, n: int) -> np.ndarray | None:
    """The n single-space-separated decimal integers (optional sign, 1 to 18 digits) of `text`, by byte arithmetic.

    None if any word is not such an integer; the caller then finds and names it.
    """
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    code = _DECIMAL[np.frombuffer(text, dtype=np.uint8)]
    gaps = np.flatnonzero(code == 12)
    if len(gaps) != n - 1 or (code == 13).any():
        return None
    s = np.concatenate([[0], gaps + 1])
    e = np.concatenate([gaps, [len(code)]])
    signed = code[s] >= 10
    first = s + signed
    digits = e - first
    if digits.min() < 1 or digits.max() > 18 or np.count_nonzero(code >= 10) - len(gaps) != signed.sum():
        return None  # an empty word, more than 18 digits, or a sign that does not start a word
    value = np.empty(n, dtype=np.int64)
    for a in range(0, n, 1 << 18):  # chunks bound the (words x digits) table
        b = min(n, a + (1 << 18))
        width = int(digits[a:b].max())
        at = e[a:b, None] + np.arange(-width, 0)
        table = np.where(at >= first[a:b, None], code[np.maximum(at, 0)], 0)
        value[a:b] = table.astype(np.int64) @ _POWERS[width - 1 :: -1]
    value[code[s] == 11] *= -1
    return value


def _plural(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _always(text: str) -> Where:
    """A `Where` that names the same place for every word."""
    return lambda _: text


def _owner(offsets: np.ndarray, k: int) -> int:
    """The row whose words start at offsets[row] and include word k."""
    return int(np.searchsorted(offsets, k, side="right")) - 1


def _count(word: bytes, what: str, where: str, source: str) -> int:
    """A non-negative integer count from a header."""
    if re.fullmatch(rb"[+-]?\d+", word) is None:
        raise GraspkitError(source, f"{where}: {what} {_show(word)} is not an integer")
    value = int(word)
    if value < 0:
        raise GraspkitError(source, f"{where}: negative {what} {value}")
    return value


# ----------------------------------------------------------------------------------------------
# Checks and triangulation shared by every format


def _check_finite(vertices: np.ndarray, where: Where, source: str) -> np.ndarray:
    ok = np.isfinite(vertices).all(axis=1)
    if not ok.all():
        r = int(np.argmin(ok))
        raise GraspkitError(source, f"coordinates contain NaN or infinite values ({where(r)})")
    return vertices


def _check_arity(n: np.ndarray, where: Where, source: str) -> None:
    small = n < 3
    if small.any():
        r = int(np.argmax(small))
        raise GraspkitError(source, f"{where(r)}: {n[r]} vertices; a face needs at least 3")


def _check_range(flat: np.ndarray, n: np.ndarray, n_vertices: int, where: Where, source: str) -> None:
    bad = (flat < 0) | (flat >= n_vertices)
    if bad.any():
        k = int(np.argmax(bad))
        r = _owner(np.cumsum(n) - n, k)
        valid = f"valid 0..{n_vertices - 1}" if n_vertices else "the file has no vertices"
        raise GraspkitError(source, f"{where(r)}: vertex index {flat[k]} out of range ({valid})")


def _fan(n: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Triangles (v0, vk, vk+1) of polygons with n[i] corners stored one after another in `flat`."""
    flat = flat.astype(np.int64, copy=False)
    if len(n) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if np.all(n == 3):
        return flat.reshape(-1, 3)
    tri = n - 2
    start = np.cumsum(n) - n
    owner = np.repeat(np.arange(len(n)), tri)
    k = np.arange(int(tri.sum())) - np.repeat(np.cumsum(tri) - tri, tri)
    a = start[owner]
    return np.stack([flat[a], flat[a + 1 + k], flat[a + 2 + k]], axis=1)


def _float64(values: np.ndarray) -> np.ndarray:
    """Binary values as float64, without numpy's warning for signalling NaNs (they are refused as NaN later)."""
    with np.errstate(invalid="ignore"):
        return values.astype(np.float64)


def _ranges(starts: np.ndarray, lengths: np.ndarray, step: int = 1) -> np.ndarray:
    """Concatenation of starts[i] + step * (0 .. lengths[i] - 1)."""
    total = int(lengths.sum())
    within = np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    return np.repeat(starts, lengths) + within * step


def _weld(points: np.ndarray) -> Arrays:
    """Merge identical corners (0.0 == -0.0) of a triangle soup into shared vertices, in order of first use."""
    _, first, group = unique_rows(points)  # first: each distinct corner's first index
    rank = np.argsort(first, kind="stable")
    renumber = np.empty(len(first), dtype=np.int64)
    renumber[rank] = np.arange(len(first))
    return points[first[rank]], renumber[group].reshape(-1, 3)


# ----------------------------------------------------------------------------------------------
