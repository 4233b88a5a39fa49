"""The ``python`` code blocks of the README and of the user guide (``docs/guide/*.md``) run.

The README's blocks run in order in one namespace; each guide page's blocks
then run in order in a namespace of their own, which starts from the
README's (the quickstart's names: ``np``, ``linpred``, ``plant``, ``K``,
``ctrl``...), each page in its own temporary directory. Each block is
compiled with its file's line numbers, so a traceback points at
``docs/guide/analysis.md, line N``. The blocks run once (headless
matplotlib); every block is then reported as its own test, so a block that
breaks does not hide the state of the others: the later blocks still run,
and a failure that may follow from an earlier one of the same page says so.
The README links every guide page, and its relative links lead to files that
exist.
"""

import os
import re
import traceback
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
GUIDE = sorted((ROOT / "docs" / "guide").glob("*.md"))
FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^`\n]*)$")


def code_blocks(text, languages=("python", "py")):
    """``(line, source)`` of every fenced block whose info string starts with one of `languages`.

    `line` is the README line of the block's first code line (1-based); the
    block is dedented by its fence's indentation (a block inside a list item).
    """
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        opening = FENCE.match(lines[i])
        i += 1
        if not opening:
            continue
        indent, fence = len(opening["indent"]), opening["fence"]
        words = opening["info"].strip().strip("{}").split()
        start, body = i + 1, []
        while i < len(lines):
            closing = FENCE.match(lines[i])
            i += 1
            if closing and closing["fence"][0] == fence[0] and len(closing["fence"]) >= len(fence) \
                    and not closing["info"].strip():
                break
            body.append(lines[i - 1][indent:] if lines[i - 1][:indent].strip() == "" else lines[i - 1])
        if words and words[0].lower() in languages:
            blocks.append((start, "\n".join(body) + "\n"))
    return blocks


def _name(path):
    return path.relative_to(ROOT).as_posix()


#: ``[(document, [(line, source)])]``: the README first (its namespace seeds the guide's), then the guide pages.
DOCUMENTS = [(path, code_blocks(path.read_text(encoding="utf-8"))) for path in [README] + GUIDE]
BLOCKS = [(_name(path), line) for path, blocks in DOCUMENTS for line, _ in blocks]


def _run(path, blocks, namespace, directory, results):
    cwd = os.getcwd()
    os.chdir(directory)
    try:
        for line, source in blocks:
            # Pad with blank lines so the compiled code carries the file's own line numbers.
            code = compile("\n" * (line - 1) + source, str(path), "exec")
            try:
                exec(code, namespace)
            except Exception as error:  # noqa: BLE001 - every failure is reported by that block's test
                results[(_name(path), line)] = (error, traceback.format_exc())
            else:
                results[(_name(path), line)] = None
    finally:
        os.chdir(cwd)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    """Run every block; ``{(document, line): None or (exception, traceback text)}``."""
    import matplotlib

    matplotlib.use("Agg")  # headless, whatever the environment says
    (readme, readme_blocks), guide = DOCUMENTS[0], DOCUMENTS[1:]
    namespace = {"__name__": "__readme__"}
    results = {}
    try:
        _run(readme, readme_blocks, namespace, tmp_path_factory.mktemp("readme"), results)
        for path, blocks in guide:
            _run(path, blocks, dict(namespace), tmp_path_factory.mktemp(path.stem), results)
    finally:
        import matplotlib.pyplot as plt

        plt.close("all")
    return results


def test_readme_and_guide_have_python_blocks():
    assert GUIDE, "no guide pages found in docs/guide/"
    assert DOCUMENTS[0][1], f"no ```python blocks found in {README}"
    assert sum(len(blocks) for _, blocks in DOCUMENTS[1:]) >= len(GUIDE) // 2, "the guide lost its examples"


@pytest.mark.slow
@pytest.mark.parametrize("document, line", BLOCKS, ids=[f"{document}:{line}" for document, line in BLOCKS])
def test_readme_block_runs(outcomes, document, line):
    outcome = outcomes[(document, line)]
    if outcome is None:
        return
    error, text = outcome
    earlier = [other for (page, other), result in outcomes.items()
               if page == document and other < line and result is not None]
    note = f"\n(the blocks at lines {earlier} failed before it; this may follow from them)" if earlier else ""
    pytest.fail(f"{document} block at line {line} raised {type(error).__name__}: {error}{note}\n{text}",
                pytrace=False)


LINK = re.compile(r"\]\((?P<target>[^)\s#]+)(?:#[^)\s]*)?\)")


def test_readme_links_every_guide_page_and_only_files_that_exist():
    readme = README.read_text(encoding="utf-8")
    targets = {match["target"] for match in LINK.finditer(readme) if "://" not in match["target"]}
    missing = sorted(target for target in targets if not (ROOT / target).exists())
    assert not missing, f"README.md links to files that do not exist: {missing}"
    unlinked = [_name(path) for path in GUIDE if _name(path) not in targets]
    assert not unlinked, f"README.md does not link these guide pages: {unlinked}"


@pytest.mark.parametrize("text, expected", [
    ("a\n```python\nx = 1\n```\n", [(3, "x = 1\n")]),
    ("```py\nx = 1\n\ny = 2\n```\n```\nnot python\n```\n```bash\nls\n```\n", [(2, "x = 1\n\ny = 2\n")]),
    ("* item\n\n  ```python\n  x = 1\n  ```\n", [(4, "x = 1\n")]),
    ("````python\n```\n````\n", [(2, "```\n")]),  # a longer fence can hold a shorter one
    ("~~~ {python}\nx\n~~~\n", [(2, "x\n")]),
])
def test_code_blocks_parser(text, expected):
    assert code_blocks(text) == expected
