"""Score mutmut's mutants without mutmut's forked workers.

mutmut forks its workers from a process that has run the suite, and the engines' thread pools
do not survive the fork: mutants whose tests run OpenVINO or Ray read "timeout" or
"segfault", and the tests that run the installed command in a subprocess never see a mutant.
This runs each mutant in a fresh copy of a commit instead: the mutant's diff (`mutmut show`)
patched in where its lines occur exactly once, PYTHONPATH and a `stereo-disp` on PATH
pointing at the copy, and the given test files run with -x in a new process.

    python -m tests.mutation_rescore PROJECT COMMIT_DIR OUT.jsonl < mutants.tsv

PROJECT: where `mutmut run` made its mutants; COMMIT_DIR: a clone of the commit to score
against (its models/ included).  Each line of mutants.tsv: NAME, TAB, test files (spaces
between), and optionally TAB and a pytest -k expression (default "not ray").  A line per
mutant goes to OUT.jsonl ("killed", "survived", "n/a" where the diff no longer applies,
"timeout"); mutants already there are skipped, so a stopped run resumes.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

TIMEOUT_S = 900


def diff_of(project: Path, name: str) -> str | None:
    shown = subprocess.run([sys.executable, "-m", "mutmut", "show", name], cwd=project,
                           capture_output=True, text=True, check=False).stdout
    start = shown.find("--- ")
    return shown[start:] if start >= 0 else None


def apply(diff: str, work: Path) -> bool:
    """Put the mutant's lines in place of the lines its hunk replaces, where those occur
    exactly once in the file (with their context, else alone; compared without indentation:
    `mutmut show` prints a method dedented but its docstring's lines as they are).  False
    where the code has changed since."""
    path = work / re.search(r"^--- (?:a/)?(\S+)", diff, re.MULTILINE).group(1)
    text = path.read_text().split("\n")
    for hunk in re.split(r"^@@.*@@\n", diff.split("\n", 2)[2], flags=re.MULTILINE)[1:]:
        lines = [line or " " for line in hunk.rstrip("\n").split("\n")]
        starts = places(text, [line[1:] for line in lines if line[0] in " -"])
        if len(starts) != 1:  # the context has changed since: the removed lines alone, then
            lines = [line for line in lines if line[0] != " "]
            starts = places(text, [line[1:] for line in lines if line[0] == "-"])
        if len(starts) != 1:
            return False
        start = starts[0]
        old = [line[1:] for line in lines if line[0] in " -"]
        first = next((k for k, line in enumerate(line for line in lines if line[0] in " -")
                      if line[0] == "-"), 0)
        shift = indentation(text[start + first]) - indentation(old[first])
        replaced, at = [], start
        for line in lines:
            if line[0] == " ":
                replaced.append(text[at])
            elif line[0] == "+":
                body = line[1:]
                replaced.append(" " * (indentation(body) + shift) + body.lstrip()
                                if body.strip() else "")
            at += line[0] in " -"
        text[start:start + len(old)] = replaced
    path.write_text("\n".join(text))
    return True


def places(text: list[str], block: list[str]) -> list[int]:
    """Where `block` occurs in `text`, line by line, indentation aside."""
    return [start for start in range(len(text) - len(block) + 1) if block
            and all(text[start + k].strip() == line.strip() for k, line in enumerate(block))]


def indentation(line: str) -> int:
    return len(line) - len(line.lstrip())


def score(project: Path, commit_dir: Path, name: str, tests: list[str], only: str) -> str:
    diff = diff_of(project, name)
    scratch = Path(tempfile.mkdtemp(prefix="rescore-"))
    work = scratch / "copy"
    try:
        subprocess.run(["git", "-c", "advice.detachedHead=false", "clone", "-q", "--shared",
                        str(commit_dir), str(work)], check=True)
        if diff is None or not apply(diff, work):
            return "n/a"
        bin_dir = work / ".bin"
        bin_dir.mkdir()
        command = bin_dir / "stereo-disp"
        command.write_text(f"#!{sys.executable}\nimport sys\nsys.path.insert(0, {str(work)!r})\n"
                           "from stereo_cli.cli import main\nsys.exit(main())\n")
        command.chmod(0o755)
        env = dict(os.environ, PYTHONPATH=str(work), OMP_NUM_THREADS="1",
                   PATH=f"{bin_dir}:{os.environ['PATH']}")
        try:
            run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p",
                                  "no:cacheprovider", *tests, "-k", only], cwd=work, env=env,
                                 capture_output=True, text=True, timeout=TIMEOUT_S,
                                 check=False)
        except subprocess.TimeoutExpired:
            return "timeout"
        return {0: "survived", 1: "killed"}.get(run.returncode, f"exit {run.returncode}")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def main() -> None:
    project, commit_dir, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    done = {json.loads(line)["name"] for line in out.read_text().splitlines()} \
        if out.exists() else set()
    for line in sys.stdin:
        name, tests, *only = line.rstrip("\n").split("\t")
        if name in done:
            continue
        status = score(project, commit_dir, name, tests.split(), only[0] if only else "not ray")
        with out.open("a") as handle:
            handle.write(json.dumps({"name": name, "status": status}) + "\n")
        print(name, status, flush=True)


if __name__ == "__main__":
    main()
