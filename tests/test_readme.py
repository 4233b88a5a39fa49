"""The README's ``python`` code blocks run, in order, in one namespace.

Each block is compiled with its README line numbers, so a traceback points
at ``README.md, line N``. The blocks run once (headless matplotlib, in a
temporary directory); every block is then reported as its own test, so a
block that breaks does not hide the state of the others: the later blocks
still run, and a failure that may follow from an earlier one says so.
"""

import os
import re
import traceback
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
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


BLOCKS = code_blocks(README.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    """Run every block in order in one namespace; ``{line: None or (exception, traceback text)}``."""
    import matplotlib

    matplotlib.use("Agg")  # headless, whatever the environment says
    namespace = {"__name__": "__readme__"}
    results = {}
    cwd = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("readme"))
    try:
        for line, source in BLOCKS:
            # Pad with blank lines so the compiled code carries the README's own line numbers.
            code = compile("\n" * (line - 1) + source, str(README), "exec")
            try:
                exec(code, namespace)
            except Exception as error:  # noqa: BLE001 - every failure is reported by that block's test
                results[line] = (error, traceback.format_exc())
            else:
                results[line] = None
    finally:
        os.chdir(cwd)
        import matplotlib.pyplot as plt

        plt.close("all")
    return results


def test_readme_has_python_blocks():
    assert BLOCKS, f"no ```python blocks found in {README}"


@pytest.mark.slow
@pytest.mark.parametrize("line", [line for line, _ in BLOCKS], ids=[f"README.md:{line}" for line, _ in BLOCKS])
def test_readme_block_runs(outcomes, line):
    outcome = outcomes[line]
    if outcome is None:
        return
    error, text = outcome
    earlier = [other for other, result in outcomes.items() if other < line and result is not None]
    note = f"\n(the blocks at lines {earlier} failed before it; this may follow from them)" if earlier else ""
    pytest.fail(f"README.md block at line {line} raised {type(error).__name__}: {error}{note}\n{text}",
                pytrace=False)


@pytest.mark.parametrize("text, expected", [
    ("a\n```python\nx = 1\n```\n", [(3, "x = 1\n")]),
    ("```py\nx = 1\n\ny = 2\n```\n```\nnot python\n```\n```bash\nls\n```\n", [(2, "x = 1\n\ny = 2\n")]),
    ("* item\n\n  ```python\n  x = 1\n  ```\n", [(4, "x = 1\n")]),
    ("````python\n```\n````\n", [(2, "```\n")]),  # a longer fence can hold a shorter one
    ("~~~ {python}\nx\n~~~\n", [(2, "x\n")]),
])
def test_code_blocks_parser(text, expected):
    assert code_blocks(text) == expected
