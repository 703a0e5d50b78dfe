"""Every code block of the README and docs/ runs as written, and docs/api.md covers the public API.

Fenced ```python blocks are executed as scripts, ```console and ```sh blocks have their
``$ graspkit ...`` lines run as commands, each in a temporary directory holding the files the
docs name (the shipped meshes, `scan.ply`, `part.stl`, `bunny.obj`, a saved `result.json`). A
block preceded by ``<!-- not-run: reason -->`` is skipped with that reason. Blocks of one page
run in order in one directory, so a block may use what an earlier one wrote. The README's blocks
are in the fast suite; the docs pages' are marked slow (they run experiments' worth of searches).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import REPO

import graspkit
from graspkit.shapes import bean

DOCS = REPO / "docs"
RUNNABLE = {"python", "console", "sh", "shell", "bash"}
FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w+-]*)[^\n]*\n(?P<body>.*?)^(?P=indent)```[ \t]*$", re.S | re.M)
NOT_RUN = re.compile(r"<!--\s*not-run:\s*(?P<reason>.*?)\s*-->\s*$")
#: pages other parts of the project write, linked from here before they exist in this checkout
PENDING_PAGES = {"cli.md", "install.md", "algorithm.md", "result-format.md", "meshes.md", "certify.md",
                 "performance-startup.md"}  # fmt: skip
#: the user pages this suite holds to "no commits, lettered runs, issue numbers or machine load"
USER_PAGES = ["README.md", *sorted(str(p.relative_to(REPO)) for p in (REPO / "docs").glob("*.md"))]


@dataclass(frozen=True)
class Block:
    page: str  # path relative to the repository
    index: int  # position among the page's fenced blocks
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    skip: str | None  # the not-run reason, if any

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def blocks_of(page: Path, root: Path = REPO) -> list[Block]:
    """The fenced code blocks of a Markdown page, with the not-run marker of the line before each."""
    text = page.read_text(encoding="utf-8")
    out = []
    for i, m in enumerate(FENCE.finditer(text)):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marker = NOT_RUN.search(before.strip())
        indent = m.group("indent")
        body = "\n".join(line[len(indent):] if line.startswith(indent) else line
                         for line in m.group("body").split("\n"))  # fmt: skip
        out.append(Block(str(page.relative_to(root)), i, text.count("\n", 0, m.start()) + 1,
                         m.group("lang").lower(), body, marker.group("reason") if marker else None))  # fmt: skip
    return out


def commands(block: Block) -> list[list[str]]:
    """The ``$ graspkit ...`` lines of a console/sh block, as argument lists (without `graspkit`)."""
    out = []
    for line in block.code.splitlines():
        line = line.strip()
        if line.startswith("$ graspkit"):
            words = shlex.split(line[2:], comments=True)
            out.append(words[1:])
    return out


def runnable(block: Block) -> bool:
    return block.lang == "python" or (block.lang in RUNNABLE and bool(commands(block)))


def pages() -> list[Path]:
    return [REPO / "README.md", *sorted(DOCS.glob("*.md"))]


def all_blocks() -> list[Block]:
    return [b for page in pages() for b in blocks_of(page) if runnable(b)]


def write_placeholders(directory: Path, page_text: str) -> None:
    """The files the docs' examples name, made from graspkit's shipped bean; the saved result (a
    search, seconds of work) only for a page that names `result.json`."""
    shutil.copytree(REPO / "meshes", directory / "meshes")
    vertices, faces = bean(3)
    with open(directory / "scan.ply", "w") as f:
        f.write(
            f"ply\nformat ascii 1.0\nelement vertex {len(vertices)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
        )
        f.writelines(f"{x!r} {y!r} {z!r}\n" for x, y, z in vertices)
        f.writelines(f"3 {a} {b} {c}\n" for a, b, c in faces)
    with open(directory / "bunny.obj", "w") as f:
        f.writelines(f"v {x!r} {y!r} {z!r}\n" for x, y, z in vertices)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    with open(directory / "part.stl", "w") as f:
        f.write("solid part\n")
        for tri in vertices[faces]:
            f.write("facet normal 0 0 0\n outer loop\n")
            f.writelines(f"  vertex {x!r} {y!r} {z!r}\n" for x, y, z in tri)
            f.write(" endloop\nendfacet\n")
        f.write("endsolid part\n")
    if "result.json" in page_text:
        graspkit.synthesize(directory / "meshes" / "bean.off", restarts=2, fingertip=False).to_json(
            directory / "result.json"
        )


def env() -> dict[str, str]:
    """This checkout's graspkit first on the path, so the docs are run against the code beside them."""
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [e.get("PYTHONPATH")])])
    return e


_DIRS: dict[str, Path] = {}


@pytest.fixture
def page_dir(tmp_path_factory, request) -> Path:
    """One working directory per page, with the placeholders, shared by the page's blocks in order."""
    block: Block = request.node.callspec.params["block"]
    if block.page not in _DIRS:
        d = tmp_path_factory.mktemp(re.sub(r"\W", "_", block.page))
        write_placeholders(d, (REPO / block.page).read_text(encoding="utf-8"))
        _DIRS[block.page] = d
    return _DIRS[block.page]


def readme_api_result(directory: Path) -> None:
    """What the README's Python API example says it writes: `bean.json`, a graspkit.result/1
    document with one run per restart (`restarts=4`) whose best grasp is force-closed, with its
    three contacts in the mesh file's coordinates."""
    doc = json.loads((directory / "bean.json").read_text())
    assert doc["schema"] == "graspkit.result/1" and len(doc["runs"]) == 4
    best = graspkit.Result.from_json(directory / "bean.json").grasp
    assert best.force_closed and best.points_input.shape == (3, 3)


#: a line of a README block -> the check of what that block wrote, run right after the block (a
#: later block may replace the file); the block runs once, here, as a script a user starts
WRITES = {'result.to_json("bean.json")': readme_api_result}


def _param(b: Block):
    marks = [] if b.page == "README.md" else [pytest.mark.slow]
    return pytest.param(b, id=b.id, marks=marks)


@pytest.mark.parametrize("block", [_param(b) for b in all_blocks()])
def test_code_block_runs(block: Block, page_dir: Path) -> None:
    if block.skip:
        pytest.skip(f"{block.id}: not run: {block.skip}")
    if block.lang == "python":
        script = page_dir / f"block_{block.index}.py"
        script.write_text(block.code, encoding="utf-8")
        res = subprocess.run([sys.executable, script.name], cwd=page_dir, env=env(), capture_output=True,
                             text=True, timeout=900)  # fmt: skip
        assert res.returncode == 0, f"{block.id}: the python block failed:\n{res.stdout[-2000:]}{res.stderr[-3000:]}"
        for line, check in WRITES.items():
            if block.page == "README.md" and line in block.code:
                check(page_dir)
        return
    for argv in commands(block):
        res = subprocess.run([sys.executable, "-m", "graspkit", *argv], cwd=page_dir, env=env(),
                             capture_output=True, text=True, timeout=900)  # fmt: skip
        assert res.returncode == 0, (
            f"{block.id}: `graspkit {shlex.join(argv)}` exited {res.returncode}:\n{res.stderr[-3000:]}"
        )


def test_blocks_are_found_and_markers_read(tmp_path) -> None:
    page = tmp_path / "p.md"
    page.write_text("text\n\n```python\nx = 1\n```\n\n<!-- not-run: needs a cluster -->\n```sh\n$ graspkit run a.off\n"
                    "```\n\n  ```console\n  $ graspkit plugins  # comment\n  ```\n\n```\nplain\n```\n")  # fmt: skip
    found = [(b.lang, b.code, b.skip, b.line) for b in blocks_of(page, tmp_path)]
    assert found == [("python", "x = 1\n", None, 3), ("sh", "$ graspkit run a.off\n", "needs a cluster", 8),
                     ("console", "$ graspkit plugins  # comment\n", None, 12), ("", "plain\n", None, 16)]  # fmt: skip
    blocks = blocks_of(page, tmp_path)
    assert commands(blocks[1]) == [["run", "a.off"]] and commands(blocks[2]) == [["plugins"]]
    assert [runnable(b) for b in blocks] == [True, True, True, False]


def test_the_readme_has_runnable_blocks_and_its_test_command_excludes_slow_tests() -> None:
    readme = [b for b in all_blocks() if b.page == "README.md"]
    assert any(b.lang == "python" and not b.skip for b in readme)
    text = (REPO / "README.md").read_text()
    api = text.split("## Python API\n", 1)[1].split("\n## ", 1)[0]
    api_blocks = [b for b in readme if b.lang == "python" and not b.skip and b.code in api]
    assert len(api_blocks) >= 2
    for line in WRITES:  # every check of what a block writes has its one block, in the Python API section
        assert sum(line in b.code for b in readme) == 1 and any(line in b.code for b in api_blocks), line
    assert '-m "not slow"' in text, "the README's test command should leave out the slow tests"


# --------------------------------------------------------------------------- the API reference


def test_api_reference_covers_every_public_name() -> None:
    text = (DOCS / "api.md").read_text(encoding="utf-8")
    headings = set(re.findall(r"^## `graspkit\.(\w+)`", text, flags=re.M))
    missing = [name for name in graspkit.__all__ if name not in headings]
    assert not missing, f"docs/api.md lacks {missing}: run python scripts/make_api_docs.py"
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        import make_api_docs
    finally:
        sys.path.pop(0)
    for name in graspkit.__all__:
        obj = getattr(graspkit, name)
        if isinstance(obj, type):
            for member, _, _ in make_api_docs.members(obj):
                assert f"### `{name}.{member}`" in text, f"docs/api.md lacks {name}.{member}"
            for field in getattr(obj, "__dataclass_fields__", {}):
                assert f"| `{field}` |" in text, f"docs/api.md lacks the field {name}.{field}"


def test_api_reference_is_what_the_script_writes() -> None:
    res = subprocess.run([sys.executable, str(REPO / "scripts" / "make_api_docs.py"), "--check"], env=env(),
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr


# --------------------------------------------------------------------------- links and wording


def test_relative_links_resolve() -> None:
    broken, pending = [], []
    for page in pages():
        text = FENCE.sub("", page.read_text(encoding="utf-8"))
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if re.match(r"[a-z]+:", target):
                continue
            path = (page.parent / target).resolve()
            if not path.exists():
                where = f"{page.relative_to(REPO)} -> {target}"
                (pending if path.name in PENDING_PAGES and path.parent == DOCS else broken).append(where)
    assert not broken, f"links to files that do not exist: {broken}"
    if pending:
        pytest.skip(f"links to pages written elsewhere, not in this checkout yet: {pending}")


HISTORY = [
    (re.compile(r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b"), "a commit hash"),
    (re.compile(r"\bissues?\s*#?\d+|#\d{1,3}\b", re.I), "an issue number"),
    (re.compile(r"\bruns? [A-J]\b(?![a-z])"), "a lettered run"),
    # "load 1.1-1.4", "at load average 2.2", "(load about 2)"; not a timing such as "load 0.41s"
    (re.compile(r"\bload(?: average)?(?: of| about)? \d+(?:\.\d+)?(?!\d|\.\d|s\b)", re.I), "the machine's load"),
]


def test_user_pages_cite_no_commits_runs_issues_or_load() -> None:
    found = []
    for name in USER_PAGES:
        path = REPO / name
        if not path.exists():
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for pattern, what in HISTORY:
                if pattern.search(line):
                    found.append(f"{name}:{number}: {what}: {line.strip()[:100]}")
    assert not found, "history belongs in CHANGELOG.md:\n" + "\n".join(found)
