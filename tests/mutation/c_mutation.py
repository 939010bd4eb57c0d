"""Mutation testing of the C runtime: one mutant at a time, the FMUs rebuilt from the mutated copy, the module's tests.

Usage (in a scratch clone, as tests/mutation/run.sh runs it; tests/mutation/README.md)::

    python tests/mutation/c_mutation.py run MODULE.c OUT.jsonl SAMPLE SEED -- PYTEST ARGUMENTS...
    python tests/mutation/c_mutation.py again MODULE.c OUT.jsonl SAMPLE SEED -- ...   # the survivors once more
    python tests/mutation/c_mutation.py list MODULE.c            # every mutant, one a line
    python tests/mutation/c_mutation.py report OUT.jsonl ...     # the table, with tests/mutation/equivalent.json
    python tests/mutation/c_mutation.py try MODULE.c ID -- PYTEST ARGUMENTS...  # one mutant, by its id or key

The operators are the usual ones for C, each applied alone at one place of the source: a relational
operator moved across its boundary (``<`` and ``<=``, ``>`` and ``>=``), ``==`` and ``!=`` swapped, an ``if``
or ``while`` condition negated, a ``!`` removed, ``+ - * /`` and ``+= -= *= /= ++ --`` replaced by their
inverse, ``&&`` and ``||`` swapped, ``& | << >>`` and ``&= |=`` swapped, a ``~`` removed, an integer or
floating constant moved by +1 and by -1, and a statement deleted (a ``return``, ``break``, call or assignment).
Comments, strings and preprocessor lines other than the bodies of ``#define`` are left alone.

``run`` orders the mutants by a hash of ``SEED`` and each mutant's key (its line's text, its place in the line,
the operator and the replacement: an edit elsewhere in the file moves no other mutant in or out of the sample),
and takes them in that order until ``SAMPLE`` of them compile (``gcc -fsyntax-only`` with the FMUs' flags
against the generated headers of a built FMU; the others are counted as stillborn) and are in this build (a
mutant whose preprocessed source, ``gcc -E``, is the original's is in code this platform does not compile, such
as an ``#ifdef _WIN32`` branch: no test here can see it, so it is skipped and counted apart, and a record of it
from an earlier run is dropped from ``OUT.jsonl``). Each is written over the
module in ``fmu_src/runtime``, and ``python -m pytest PYTEST ARGUMENTS`` runs: its session fixtures build the
FMUs from that source with the documented gcc command (``build_tools.export``). A test that fails, a crash or
a timeout kills the mutant. The original file is put back after every mutant, and the results go to
``OUT.jsonl`` as they come (a run that is started again skips the mutants it has).
"""
from __future__ import annotations

import bisect
import difflib
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUNTIME = ROOT / "fmu_src" / "runtime"
TRIAGE = Path(__file__).with_name("equivalent.json")  #: module -> mutant key -> why it is equivalent

TOKEN = re.compile(r"""
    (?P<space>\s+|\\\n)
  | (?P<comment>/\*.*?\*/|//[^\n]*)
  | (?P<string>"(?:\\.|[^"\\\n])*"|'(?:\\.|[^'\\\n])*')
  | (?P<number>0[xX][0-9a-fA-F]+[uUlL]*|(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?[fFuUlL]*)
  | (?P<name>[A-Za-z_]\w*)
  | (?P<op>\.\.\.|<<=|>>=|->|\+\+|--|<<|>>|<=|>=|==|!=|&&|\|\||[-+*/%&|^]=|\#\#|[-+*/%&|^!~<>=?:;,.()\[\]{}\#])
""", re.S | re.X)
#: operator -> its mutants (binary operators only; unary ones are told apart by the token before)
SWAPS = {"<": ["<="], "<=": ["<"], ">": [">="], ">=": [">"], "==": ["!="], "!=": ["=="],
         "+": ["-"], "-": ["+"], "*": ["/"], "/": ["*"], "%": ["*"], "+=": ["-="], "-=": ["+="], "*=": ["/="],
         "/=": ["*="], "++": ["--"], "--": ["++"], "&&": ["||"], "||": ["&&"], "&": ["|"], "|": ["&"],
         "^": ["&"], "<<": [">>"], ">>": ["<<"], "&=": ["|="], "|=": ["&="]}
KIND = {"<": "relational", "<=": "relational", ">": "relational", ">=": "relational", "==": "equality",
        "!=": "equality", "&&": "logical", "||": "logical", "&": "bitwise", "|": "bitwise", "^": "bitwise",
        "<<": "bitwise", ">>": "bitwise", "&=": "bitwise", "|=": "bitwise"}
TYPE_WORDS = {"char", "int", "unsigned", "signed", "double", "float", "long", "short", "void", "const", "static",
              "struct", "enum", "union", "volatile", "size_t", "ssize_t", "ptrdiff_t", "uint64_t", "va_list", "FILE",
              "FW_INTERNAL", "typedef", "extern", "__thread", "__attribute__"}
CONTROL = {"if", "for", "while", "switch", "do", "else", "case", "default", "goto"}


@dataclass
class Token:
    kind: str
    text: str
    start: int
    line: int
    col: int


@dataclass
class Mutant:
    id: str          #: line:column:operator:replacement, for people
    key: str         #: the same by the line's text: unchanged when other lines change (sampling, runs, triage)
    operator: str
    line: int
    start: int
    end: int
    replacement: str

    def apply(self, source: str) -> str:
        return source[:self.start] + self.replacement + source[self.end:]


def tokens(source: str) -> list[Token]:
    """The code tokens of a C file: no comments, strings or preprocessor lines (but the bodies of #define)."""
    out, pos, line_starts = [], 0, [0] + [m.end() for m in re.finditer(r"\n", source)]

    def where(offset):
        line = bisect.bisect_right(line_starts, offset) - 1
        return line + 1, offset - line_starts[line] + 1
    while pos < len(source):
        directive = re.match(r"[ \t]*#[ \t]*(\w+)((?:[^\n\\]|\\.)*)", source[pos:], re.S) \
            if pos == 0 or source[pos - 1] == "\n" else None
        if directive:
            if directive.group(1) == "define":  # the body only: after the name and its parameter list
                head = re.match(r"[ \t]*#[ \t]*define[ \t]+\w+(\([^)]*\))?", source[pos:])
                body = source[pos + head.end():pos + directive.end()]
                out += [Token(t.kind, t.text, t.start + pos + head.end(), *where(t.start + pos + head.end()))
                        for t in tokens(body.replace("\\\n", "  "))]
            pos += directive.end()
            continue
        m = TOKEN.match(source, pos)
        if m is None:
            raise ValueError(f"cannot read the C source at line {where(pos)[0]}: {source[pos:pos + 20]!r}")
        if m.lastgroup in ("number", "name", "op"):
            out.append(Token(m.lastgroup, m.group(), pos, *where(pos)))
        pos = m.end()
    return out


def _operand_end(t: Token | None) -> bool:
    """Whether a token can end an operand (so that the next operator is binary)."""
    return t is not None and (t.kind == "number" or t.text in (")", "]") or
                              (t.kind == "name" and t.text not in TYPE_WORDS and t.text not in CONTROL
                               and t.text not in ("return", "sizeof") and not _type_name(t.text)))


def _type_name(name: str) -> bool:
    """A typedef name by its look (ModelInstance, PyObject, fmi2Component, Py_ssize_t, pthread_key_t)."""
    return bool(re.fullmatch(r"[A-Z][a-z]\w*|fmi[23][A-Z]\w*|Py_\w+|\w+_t", name)) and not name.isupper()


def _matching(toks: list[Token]) -> dict[int, int]:
    stack, pairs = [], {}
    for k, t in enumerate(toks):
        if t.text in "([{" and t.kind == "op":
            stack.append(k)
        elif t.text in ")]}" and t.kind == "op" and stack:
            pairs[stack.pop()] = k
    return pairs


def mutants(source: str) -> list[Mutant]:
    """Every mutant of ``source``, in source order."""
    toks = tokens(source)
    pairs = _matching(toks)
    closes_header = {pairs[k + 1] for k, t in enumerate(toks[:-1])
                     if t.text in ("if", "while", "for", "switch") and toks[k + 1].text == "(" and k + 1 in pairs}
    out = []
    lines = source.splitlines()
    seen, nth = {}, []  # the how-many-th line of the same text each line is
    for text in lines:
        nth.append(seen.get(text.strip(), 0))
        seen[text.strip()] = nth[-1] + 1

    def mutant(operator, t, start, end, replacement, shown):
        text = lines[t.line - 1]
        key = f"{text.strip()} #{nth[t.line - 1]} @{t.col - (len(text) - len(text.lstrip()))} {operator} {shown}"
        return Mutant(f"{t.line}:{t.col}:{operator}:{shown}", key, operator, t.line, start, end, replacement)

    def add(operator, first, last, replacement):
        start, end = toks[first].start, toks[last].start + len(toks[last].text)
        out.append(mutant(operator, toks[first], start, end, replacement, replacement))
    depth = 0
    for k, t in enumerate(toks):
        before = toks[k - 1] if k > 0 else None
        if t.kind == "op":
            depth += t.text == "("
            depth -= t.text == ")"
            unary = not _operand_end(before)
            if t.text in SWAPS and not (unary and t.text in ("+", "-", "*", "&")):
                for r in SWAPS[t.text]:
                    add(KIND.get(t.text, "arithmetic"), k, k, r)
            if t.text in ("!", "~"):  # always unary
                add("negation" if t.text == "!" else "bitwise", k, k, "")
        elif t.kind == "number" and not _in_declared_size(toks, k, pairs):
            for delta in (1, -1):
                r = _moved(t.text, delta)
                if r is not None:
                    add("constant", k, k, r)
        elif t.text in ("if", "while") and k + 1 in pairs and toks[k + 1].text == "(":
            close = pairs[k + 1]
            inner = source[toks[k + 2].start:toks[close].start]
            out.append(mutant("negation", t, toks[k + 1].start, toks[close].start + 1, f"(!({inner}))", "!(...)"))
        # a statement starts here: delete it (up to its ';' at the same depth)
        if depth == 0 and _statement_start(toks, k, closes_header) and _deletable(toks, k):
            end = _statement_end(toks, k)
            if end is not None:
                add("deletion", k, end, ";")
    return sorted(out, key=lambda m: (m.start, m.id))


def _in_declared_size(toks, k, pairs) -> bool:
    """A constant that sizes an array in a declaration (char text[512]): moving it changes no behaviour."""
    if k == 0 or toks[k - 1].text != "[" or k + 1 >= len(toks) or toks[k + 1].text != "]":
        return False
    j = k - 1
    while j > 0 and toks[j - 1].text not in (";", "{", "}"):
        j -= 1
    return toks[j].text in TYPE_WORDS or _type_name(toks[j].text)


def _moved(text: str, delta: int) -> str | None:
    """A numeric literal moved by delta, in C; None if that changes nothing."""
    m = re.fullmatch(r"(0[xX][0-9a-fA-F]+|\d+)([uUlL]*)", text)
    if m:
        value = int(m.group(1), 0) + delta
        if value < 0:
            return None if m.group(2) else "(-1)"
        return (hex(value) if m.group(1)[:2].lower() == "0x" else str(value)) + m.group(2)
    value = float(text.rstrip("fFlL"))
    moved = value + delta
    return None if moved == value else repr(moved)


def _statement_start(toks, k, closes_header) -> bool:
    if k == 0:
        return True
    before = toks[k - 1]
    return before.text in (";", "{", "}", "else") or (k - 1) in closes_header or \
        (before.text == ":" and k >= 3 and (toks[k - 3].text == "case" or toks[k - 2].text == "default"))


def _deletable(toks, k) -> bool:
    """A return, break, continue, call or assignment (not a declaration, a control statement or a label)."""
    t = toks[k]
    if t.text in ("return", "break", "continue"):
        return True
    if t.kind != "name" or t.text in TYPE_WORDS or t.text in CONTROL or _type_name(t.text) or k + 1 >= len(toks):
        return t.text in ("++", "--", "*") and k + 1 < len(toks) and toks[k + 1].kind == "name"
    return toks[k + 1].text in ("(", "=", "+=", "-=", "*=", "/=", "|=", "&=", "^=", "->", ".", "[", "++", "--")


def _statement_end(toks, k) -> int | None:
    depth = 0
    for j in range(k, len(toks)):
        depth += toks[j].text in ("(", "[", "{")
        depth -= toks[j].text in (")", "]", "}")
        if depth < 0:
            return None
        if depth == 0 and toks[j].text == ";":
            return j
    return None


def sample_order(all_mutants: list[Mutant], seed: int) -> list[Mutant]:
    """The mutants in a seeded random order: by a hash of the seed and each one's key, so that a seed picks the
    same mutants every time, and an edit elsewhere in the file changes none of the others' places."""
    return sorted(all_mutants, key=lambda m: hashlib.sha256(f"{seed}:{m.key}".encode()).hexdigest())


# ------------------------------------------------------------------ running
def _gcc(source: str, name: str, headers: Path, mode: str) -> subprocess.CompletedProcess:
    """gcc with the FMUs' language flags in ``mode`` (``-fsyntax-only``, ``-E``) on ``source`` against a built
    FMU's ``sources/``."""
    from grindfmu.build_tools.export.sources import CFLAGS
    with tempfile.TemporaryDirectory(prefix="grindfmu_mutant_") as tmp:
        path = Path(tmp) / name
        path.write_text(source)
        flags = [f for f in CFLAGS if f.startswith("-std") or f.startswith("-f")]
        return subprocess.run(["gcc", *flags, mode, "-P", "-I", str(headers), str(path)], capture_output=True,
                              text=True)


def compiles(source: str, name: str, headers: Path) -> bool:
    """Whether a mutated module compiles with the FMUs' flags against a built FMU's ``sources/``."""
    return _gcc(source, name, headers, "-fsyntax-only").returncode == 0


def preprocessed(source: str, name: str, headers: Path) -> str:
    """The translation unit this platform's build compiles from ``source`` (``gcc -E``, no line markers)."""
    return _gcc(source, name, headers, "-E").stdout


def headers_for(name: str, folder: Path) -> Path:
    """The generated sources of an FMU that compiles ``name``: its ``sources/`` folder, unzipped."""
    from grindfmu.build_tools.export.fmus import build_all
    runtime = "python" if name == "backend_python.c" else "c"
    fmu = build_all(folder, runtime=runtime, fmi_version=3 if name == "fmi3_functions.c" else 2,
                    platforms="host")["controller"]
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder / "unzipped")
    return folder / "unzipped" / "sources"


def run_tests(pytest_args: list[str], timeout: float) -> tuple[str, float, str]:
    """(outcome, seconds, the end of pytest's output) of one pytest session in a fresh FMU cache."""
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="grindfmu_mutant_cache_") as cache:
        env = {**os.environ, "MPLBACKEND": "Agg", "GRINDFMU_CACHE": cache}
        process = subprocess.Popen([sys.executable, "-m", "pytest", *pytest_args], cwd=ROOT, env=env, text=True,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            output, _ = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:  # a mutant that loops: the session and everything it started
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            return "killed (timeout)", time.monotonic() - started, ""
        except BaseException:  # this run is stopped: its session too
            os.killpg(process.pid, signal.SIGKILL)
            raise
    outcome = "survived" if process.returncode == 0 else f"killed (exit {process.returncode})"
    return outcome, time.monotonic() - started, output[-1500:]


def clean_tree() -> bool:
    status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                            text=True)
    return status.returncode == 0 and status.stdout.strip() == ""


def run(module: str, out: Path, sample: int, seed: int, pytest_args: list[str], again: bool = False) -> None:
    """Run the sample of ``module``'s mutants not in ``out`` yet (``again``: and its survivors once more)."""
    path = RUNTIME / module
    for stop in (signal.SIGTERM, signal.SIGHUP):  # stopped: the finally below puts the original back
        signal.signal(stop, lambda number, frame: sys.exit(f"stopped by signal {number}"))
    if not clean_tree():
        sys.exit(f"{ROOT} has uncommitted changes: run the mutants in a scratch clone (tests/mutation/README.md)")
    original = path.read_text()
    done = {}
    if out.exists():
        done = {r["key"]: r for r in map(json.loads, out.read_text().splitlines())}
        if again:
            done = {k: r for k, r in done.items() if r["outcome"] != "survived"}
            out.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    with tempfile.TemporaryDirectory(prefix="grindfmu_headers_") as tmp:
        headers = headers_for(module, Path(tmp))
        outcome, baseline, tail = run_tests(pytest_args, timeout=3600)
        if outcome != "survived":
            sys.exit(f"the unmutated {module} fails its tests:\n{tail}")
        print(f"{module}: the tests pass unmutated in {baseline:.0f} s", flush=True)
        kept = stillborn = absent = 0
        built = preprocessed(original, module, headers)
        for m in sample_order(mutants(original), seed):
            if sample and kept >= sample:
                break
            mutated = m.apply(original)
            if not compiles(mutated, module, headers):
                stillborn += 1
                continue
            if preprocessed(mutated, module, headers) == built:  # in code this platform does not compile
                absent += 1
                if done.pop(m.key, None) is not None:
                    out.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
                continue
            kept += 1
            if m.key in done:
                continue
            try:
                path.write_text(mutated)
                outcome, seconds, tail = run_tests(pytest_args, timeout=2 * baseline + 60)
            finally:
                path.write_text(original)
            diff = "".join(difflib.unified_diff(original.splitlines(True), mutated.splitlines(True), module, module,
                                                n=0))
            record = {**asdict(m), "module": module, "outcome": outcome, "seconds": round(seconds, 1),
                      "diff": diff, "tail": tail if outcome == "survived" else ""}
            done[m.key] = record
            with out.open("a") as f:
                f.write(json.dumps(record) + "\n")
            print(f"[{kept}/{sample or '-'}] {m.id}: {outcome} ({seconds:.0f} s)", flush=True)
        print(f"{module}: {kept} mutants run, {stillborn} stillborn (did not compile) and {absent} not in this "
              f"build (the same preprocessed source) skipped", flush=True)


def report(paths: list[Path]) -> str:
    """The Markdown table of the runs in ``paths``, the survivors triaged by tests/mutation/equivalent.json."""
    triage = json.loads(TRIAGE.read_text()) if TRIAGE.exists() else {}
    rows = ["| module | mutants | killed | survived: equivalent | survived: not equivalent | score "
            "(killed / non-equivalent) |", "|---|---|---|---|---|---|"]
    for path in paths:
        records = [json.loads(line) for line in path.read_text().splitlines()]
        module = records[0]["module"]
        equivalent = set(triage.get(module, {}))  # keys
        killed = sum(r["outcome"].startswith("killed") for r in records)
        survivors = [r for r in records if r["outcome"] == "survived"]
        eq = sum(r["key"] in equivalent for r in survivors)
        alive = len(survivors) - eq
        score = killed / (killed + alive) if killed + alive else 1.0
        rows.append(f"| {module} | {len(records)} | {killed} | {eq} | {alive} | {100 * score:.1f} % |")
    return "\n".join(rows)


def main(argv: list[str]) -> None:
    command, *args = argv
    if command == "list":
        for m in mutants((RUNTIME / args[0]).read_text()):
            print(f"{m.id}  [{m.key}]")
    elif command in ("run", "again"):
        module, out, sample, seed, dashes, *pytest_args = args
        assert dashes == "--", f"usage: {command} MODULE OUT SAMPLE SEED -- PYTEST ARGUMENTS"
        run(module, Path(out), int(sample), int(seed), pytest_args, again=command == "again")
    elif command == "report":
        print(report([Path(a) for a in args]))
    elif command == "try":  # one mutant by its id or key, against the tests given: try MODULE ID -- PYTEST ARGS
        module, wanted, dashes, *pytest_args = args
        path = RUNTIME / module
        original = path.read_text()
        m = next(m for m in mutants(original) if wanted in (m.id, m.key))
        try:
            path.write_text(m.apply(original))
            outcome, seconds, tail = run_tests(pytest_args, timeout=3600)
        finally:
            path.write_text(original)
        print(f"{m.id} [{m.key}]: {outcome} ({seconds:.0f} s)\n{tail if outcome == 'survived' else ''}")
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])
