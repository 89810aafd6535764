"""Every code block of README.md and docs/*.md runs as written.

Rules:

* fenced blocks tagged ``bash``, ``sh`` or ``python`` are run; blocks tagged ``console``,
  ``text``, ``toml``, ``json`` (or untagged) are shown, not run;
* a block whose line above (blank lines aside) is ``<!-- no-run: reason -->`` is skipped;
* a block whose line above is ``<!-- slow: reason -->`` runs only in CI (``CI`` set, as CI
  services do) or with ``LABQC_DOCS_SLOW=1``; a developer's run skips it. The other blocks
  together take about 85 s of CPU (most of it the session's first FE compliance matrices and
  numba compilations); the one slow block (design.md's finite-specimen design by simulation)
  about 70 s more;
* the guides whose ``bash`` blocks ``tests/test_demo_docs.py`` runs (with checks of what they
  write) are not run twice;
* one file's blocks run in order in one fresh working folder holding the repository's
  ``calibration/`` and ``examples/`` (copies), so an earlier block can make
  the data a later one reads; a ``bash``/``sh`` block runs with ``bash -e -o pipefail``, a
  ``python`` block in a fresh interpreter; each with a time limit (``LABQC_DOCS_TIMEOUT``
  seconds, default 300);
* a failure names the file, the block's first line number and the block's stderr.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RUN = {"bash", "sh", "python"}
SHOWN = {"console", "text", "toml", "json", ""}
TIMEOUT = float(os.environ.get("LABQC_DOCS_TIMEOUT", "300"))
SLOW = any(os.environ.get(k, "") not in ("", "0", "false")
           for k in ("LABQC_DOCS_SLOW", "CI"))
_FENCE = re.compile(r"^(?P<indent>[ ]{0,3})(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^`\n]*)$")
_MARK = re.compile(r"^<!--\s*(?P<kind>no-run|slow)\s*:\s*(?P<why>.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced code block: its file, first line (1-based, the fence), language, text, and
    the ``no-run``/``slow`` mark above it (``""`` when none)."""

    path: Path
    line: int
    lang: str
    code: str
    mark: str = ""
    why: str = ""


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file, in order."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, lang = m.group("fence"), (m.group("info").split() or [""])[0].lower()
        start, body = i, []
        i += 1
        while i < len(lines) and not re.match(rf"^[ ]{{0,3}}{fence[0]}{{{len(fence)},}}\s*$",
                                              lines[i]):
            body.append(lines[i])
            i += 1
        i += 1  # the closing fence
        j = start - 1
        while j >= 0 and not lines[j].strip():
            j -= 1
        mk = _MARK.match(lines[j].strip()) if j >= 0 else None
        out.append(Block(path, start + 1, lang, "\n".join(body) + "\n",
                         mk.group("kind") if mk else "", mk.group("why") if mk else ""))
    return out


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _where(b: Block) -> str:
    return f"{b.path.relative_to(ROOT)}:{b.line}"


def _env(work: Path) -> dict[str, str]:
    env = dict(os.environ)
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    env["PYTHONPATH"] = ""  # the installed labqc, as a reader has it
    env.pop("LABQC_DOCS_SLOW", None)
    return env


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_block(b: Block, work: Path, env: dict[str, str]) -> tuple[float, float]:
    """Run one block in ``work``; return its wall and CPU time [s]; fail naming the file and
    line."""
    if b.lang == "python":
        args = [sys.executable, "-c", b.code]
    else:
        args = ["bash", "-e", "-o", "pipefail", "-c", b.code]
    t0, c0 = time.perf_counter(), _cpu()
    try:
        p = subprocess.run(args, cwd=work, env=env, capture_output=True, text=True,
                           timeout=TIMEOUT, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"{_where(b)}: the {b.lang} block ran longer than {TIMEOUT:g} s "
                    f"(LABQC_DOCS_TIMEOUT); stderr so far:\n{exc.stderr or ''}\n{b.code}")
    dt, dc = time.perf_counter() - t0, _cpu() - c0
    if p.returncode != 0:
        pytest.fail(f"{_where(b)}: the {b.lang} block exited {p.returncode}\n--- block:\n"
                    f"{b.code}--- stderr:\n{p.stderr[-4000:]}\n--- stdout:\n"
                    f"{p.stdout[-2000:]}", pytrace=False)
    return dt, dc


def _workdir(tmp_path: Path) -> Path:
    work = tmp_path / "work"
    work.mkdir()
    for name in ("calibration", "examples"):  # copies: a block cannot change the repository
        if (ROOT / name).exists():
            shutil.copytree(ROOT / name, work / name)
    return work


def _elsewhere() -> set[str]:
    """Guides whose bash blocks tests/test_demo_docs.py (or tests/test_rig_docs.py) runs
    already, with checks of what they print and write (run here only if they gain a block
    that test does not run)."""
    from tests.test_demo_docs import GUIDES

    return set(GUIDES) | {"guide-rig.md"}  # tests/test_rig_docs.py runs and checks it


@pytest.mark.parametrize("path", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_doc_code_blocks_run(path, tmp_path):
    todo = [b for b in blocks(path) if b.lang in RUN and b.mark != "no-run"]
    if not todo:
        pytest.skip(f"{path.name}: no runnable block")
    if path.name in _elsewhere() and all(b.lang == "bash" for b in todo):
        pytest.skip(f"{path.name}: its bash blocks run in tests/test_demo_docs.py")
    work = _workdir(tmp_path)
    env = _env(work)
    times, slow = [], []
    for b in todo:
        if b.mark == "slow" and not SLOW:
            slow.append(b.line)  # later blocks that need its output must be marked slow too
            continue
        times.append((b.line, *run_block(b, work, env)))
    print(f"\n{path.name}: " + ", ".join(f"line {ln} {dt:.1f} s ({dc:.1f} s CPU)"
                                         for ln, dt, dc in times)
          + (f"; slow, not run (LABQC_DOCS_SLOW=1 runs them): lines {slow}" if slow else ""))


# ----------------------------------------------------------------- the extractor itself

def test_blocks_reads_tags_marks_and_lines(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("# t\n\n```bash\necho hi\n```\n\n<!-- no-run: installs things -->\n"
                  "```python\nimport os\n```\n\n```console\n$ labqc\n```\n"
                  "<!-- slow: a minute -->\n\n````sh\n```\n````\n~~~\nplain\n~~~\n",
                  encoding="utf-8")
    got = [(b.line, b.lang, b.code, b.mark, b.why) for b in blocks(md)]
    assert got == [(3, "bash", "echo hi\n", "", ""),
                   (8, "python", "import os\n", "no-run", "installs things"),
                   (12, "console", "$ labqc\n", "", ""),
                   (17, "sh", "```\n", "slow", "a minute"),
                   (20, "", "plain\n", "", "")]


def test_every_tag_in_the_docs_is_known():
    """A block with a typo'd or new tag would silently not run; every tag is in one list."""
    unknown = [f"{_where(b)} {b.lang!r}" for p in doc_files() for b in blocks(p)
               if b.lang not in RUN | SHOWN]
    assert not unknown, f"tags neither run nor shown: {unknown}"


def test_a_failing_block_names_file_line_and_stderr(tmp_path):
    b = Block(ROOT / "README.md", 7, "bash", "echo oops >&2; exit 3\n")
    with pytest.raises(pytest.fail.Exception) as exc:
        run_block(b, tmp_path, _env(tmp_path))
    msg = str(exc.value)
    assert "README.md:7" in msg and "exited 3" in msg and "oops" in msg
