"""No function of the dashboard (`frontend/**/*.js`) is over MAX_LINES lines (issue 18).

Method, a scan and not a JavaScript parser: the source is first blanked (comments, string literals,
the text of template literals and regular-expression literals become spaces, newlines are kept, the
code inside `${...}` is scanned as code), so that only the code's own braces are left. Then every
`function name(` (declarations and named expressions, `async` and `export` included) and every arrow
function with a block body assigned to a name (`const|let|var name = (async) (...) => {`, at any
depth) is found; its parameter list is skipped by matching parentheses and its body by matching
braces. A function's length is the count of lines from the line of its name to the line of its
closing brace. Not counted: anonymous functions (callbacks such as `onclick: () => {...}`, object
methods) and arrows with an expression body; they sit inside a named function, whose length they
count towards. No browser needed: this runs in the fast suite.
"""

from __future__ import annotations

import re
from pathlib import Path

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"
MAX_LINES = 200

_REGEX_BEFORE = set("(,=:[!&|?{};+-*%<>~^") | {""}
_REGEX_KEYWORDS = {"return", "typeof", "case", "do", "else", "in", "of", "void", "yield", "await", "delete"}
_NAMED_FUNCTION = re.compile(r"\bfunction\b\s*\*?\s*([A-Za-z_$][\w$]*)\s*\(")
_NAMED_ARROW = re.compile(r"\b(?:const|let|var)\s+([A-Za-z_$][\w$]*)\s*=\s*(?:async\s*)?"
                          r"(\(|[A-Za-z_$][\w$]*\s*=>)")
_ARROW = re.compile(r"\s*=>\s*")
_SPACE = re.compile(r"\s*")


def blank(src: str) -> str:
    """`src` with comments, strings, template text and regex literals as spaces (newlines kept)."""
    out = list(src)
    n = len(src)

    def wipe(a: int, b: int) -> None:
        for k in range(a, min(b, n)):
            if out[k] != "\n":
                out[k] = " "

    def prev_token(i: int) -> str:
        j = i - 1
        while j >= 0 and out[j] in " \t\r\n":
            j -= 1
        if j < 0:
            return ""
        if out[j].isalnum() or out[j] in "_$":
            k = j
            while k >= 0 and (out[k].isalnum() or out[k] in "_$"):
                k -= 1
            return src[k + 1:j + 1]
        return out[j]

    def code(i: int, stop_at_brace: bool) -> int:
        """Scan code from i; with stop_at_brace, return at the `}` that closes a `${`."""
        depth = 0
        while i < n:
            c = src[i]
            if c in "\"'":
                j = i + 1
                while j < n and src[j] != c and src[j] != "\n":
                    j += 2 if src[j] == "\\" else 1
                wipe(i + 1, j)
                i = j + 1
            elif c == "`":
                i = template(i + 1)
            elif src.startswith("//", i):
                j = src.find("\n", i)
                j = n if j < 0 else j
                wipe(i, j)
                i = j
            elif src.startswith("/*", i):
                j = src.find("*/", i + 2)
                j = n if j < 0 else j + 2
                wipe(i, j)
                i = j
            elif c == "/" and (prev_token(i) in _REGEX_BEFORE or prev_token(i) in _REGEX_KEYWORDS):
                j, in_class = i + 1, False
                while j < n and src[j] != "\n" and (in_class or src[j] != "/"):
                    if src[j] == "\\":
                        j += 1
                    elif src[j] == "[":
                        in_class = True
                    elif src[j] == "]":
                        in_class = False
                    j += 1
                wipe(i + 1, j)
                i = j + 1
            else:
                if c == "{":
                    depth += 1
                elif c == "}":
                    if stop_at_brace and depth == 0:
                        return i + 1
                    depth -= 1
                i += 1
        return i

    def template(i: int) -> int:
        """Scan a template literal's text from i (after the backtick); return after its closing one."""
        while i < n:
            if src[i] == "\\":
                wipe(i, i + 2)
                i += 2
            elif src[i] == "`":
                return i + 1
            elif src.startswith("${", i):
                i = code(i + 2, stop_at_brace=True)
            else:
                wipe(i, i + 1)
                i += 1
        return i

    code(0, stop_at_brace=False)
    return "".join(out)


def _match(text: str, i: int, open_: str, close: str) -> int:
    """The index of the bracket that closes the one at text[i]."""
    depth = 0
    for j in range(i, len(text)):
        if text[j] == open_:
            depth += 1
        elif text[j] == close:
            depth -= 1
            if depth == 0:
                return j
    raise ValueError(f"unbalanced {open_} at {i}")


def functions(src: str) -> list[tuple[str, int, int]]:
    """(name, first line, line count) of each named function of a JavaScript source."""
    text = blank(src)
    found = []
    for m in [*_NAMED_FUNCTION.finditer(text), *_NAMED_ARROW.finditer(text)]:
        i = m.end() - 1
        if text[i] == "(":
            i = _match(text, i, "(", ")") + 1
        if m.re is _NAMED_ARROW:
            arrow = _ARROW.match(text, i) if m.group(2) == "(" else _SPACE.match(text, m.end())
            if not arrow:
                continue  # `const x = (a + b) * c`: not a function
            i = arrow.end()
            if text[i:i + 1] != "{":
                continue  # an expression body
        else:
            i = text.index("{", i)
        end = _match(text, i, "{", "}")
        first = text.count("\n", 0, m.start()) + 1
        found.append((m.group(1), first, text.count("\n", 0, end) + 2 - first))
    return found


def test_the_scan_measures_what_it_should() -> None:
    body = "\n".join(f"  x += {k}; // {{" for k in range(MAX_LINES))
    src = (f"export async function big(a = {{ b: 1 }}) {{\n{body}\n}}\n"
           "const small = (s) => {\n  const re = /[}{]\\//g;\n  return `${s.replace(re, \"}\")} }`;\n};\n"
           "const expr = (x) => x + 1;\nconst notFn = (1 + 2) * 3;\nfunction after() {\n  return '{';\n}\n"
           "let one = async x => {\n  return functions(x);\n};\n")
    assert functions(src) == [("big", 1, MAX_LINES + 2), ("after", MAX_LINES + 9, 3), ("small", MAX_LINES + 3, 4),
                             ("one", MAX_LINES + 12, 3)]


def test_no_dashboard_function_is_over_200_lines() -> None:
    files = sorted(FRONTEND.rglob("*.js"))
    assert files, FRONTEND
    seen = {}
    for path in files:
        for name, line, count in functions(path.read_text(encoding="utf-8")):
            seen[f"{path.relative_to(FRONTEND)}:{line} {name}"] = count
    assert any(k.endswith(" pageSubmit") for k in seen) and len(seen) > 50, seen  # the scan found the pages
    too_long = {k: v for k, v in seen.items() if v > MAX_LINES}
    assert not too_long, f"functions over {MAX_LINES} lines (split them along their seams): {too_long}"
