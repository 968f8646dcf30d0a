"""Writes the "One line per module" section of docs/architecture.md from the modules' own docstrings.

    python docs/module_index.py          # rewrite the section in place
    python docs/module_index.py --check  # exit 1 if the section is not what the code says

Each package gets a heading with its ``__init__`` docstring's first sentence, each module a row with its own.
tests/test_architecture.py runs the check, so the page follows the code.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"
PACKAGES = ("harness", "mavshared", "mission", "sitl")
START = "## One line per module\n"
END = "## Known leftovers\n"
#: a full stop after these is not the end of a sentence
ABBREVIATIONS = ("eq", "eqs", "Sec", "Fig", "al", "e.g", "i.e", "vs", "cf", "No")


def first_sentence(doc: str | None) -> str:
    text = " ".join((doc or "").split()).split(": - ")[0]  # a list after a colon is the detail
    for m in re.finditer(r"\.(\s|$)", text):
        word = re.split(r"[\s(]", text[: m.start()])[-1]
        if word not in ABBREVIATIONS and not re.fullmatch(r"[A-Za-z]", word):
            return text[: m.start()].replace("|", "\\|")
    return text.replace("|", "\\|")


def docstring(path: Path) -> str | None:
    return ast.get_docstring(ast.parse(path.read_text(), str(path)))


def section() -> str:
    out = [START]
    for pkg in PACKAGES:
        for folder in sorted(p for p in [ROOT / pkg, *(ROOT / pkg).rglob("*")] if (p / "__init__.py").is_file()):
            if "__pycache__" in folder.parts:
                continue
            rel = folder.relative_to(ROOT).as_posix()
            modules = sorted(p for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
            head = first_sentence(docstring(folder / "__init__.py"))
            out.append(f"\n### `{rel}/`" + (f": {head}" if head else "") + "\n")
            if modules:
                out.append("| module | what it holds |\n| --- | --- |\n")
                out += [f"| `{m.name}` | {first_sentence(docstring(m))} |\n" for m in modules]
    return "".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/architecture.md is out of date")
    args = ap.parse_args(argv)
    text = DOC.read_text()
    if START not in text or END not in text:
        print(f"{DOC}: needs the headings {START.strip()!r} and {END.strip()!r}", file=sys.stderr)
        return 2
    head, rest = text.split(START, 1)
    new = head + section() + END + rest.split(END, 1)[1]
    if args.check:
        if new != text:
            print(f"{DOC.relative_to(ROOT)} is out of date: run python docs/module_index.py", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
