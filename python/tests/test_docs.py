"""The worked example of docs/python-env.md runs as written."""

import contextlib
import io
import pathlib
import re

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "python-env.md"


def test_the_worked_example_runs_as_written():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1, "the document has one runnable example"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(blocks[0], str(DOC), "exec"), {"__name__": "__main__"})
    lines = printed.getvalue().splitlines()
    assert [line.split()[0] for line in lines[:3]] == ["REINFORCE", "M-2", "M-3"]
    for line in lines[3:]:
        p = float(line.rsplit("p = ", 1)[1])
        assert 0.0 <= p <= 1.0
