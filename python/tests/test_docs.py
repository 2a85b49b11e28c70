"""The worked example of docs/python-env.md runs as written and prints what the document says
it printed, digit for digit (the games, the learner's draws and the statistics are all seeded)."""

import contextlib
import io
import pathlib
import re

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "python-env.md"


def test_the_worked_example_runs_as_written_and_prints_what_the_document_shows():
    text = DOC.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1, "the document has one runnable example"
    shown = re.search(r"What it printed.*?```text\n(.*?)```", text, flags=re.S)
    assert shown, "the document shows what the example printed"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(blocks[0], str(DOC), "exec"), {"__name__": "__main__"})
    lines = printed.getvalue().splitlines()
    assert [line.split()[0] for line in lines[:3]] == ["REINFORCE", "M-2", "M-3"]
    assert lines == shown.group(1).splitlines()
