"""Usage errors through the real CLI entry point: typer's message and exit code 2, no traceback."""

from __future__ import annotations

import pytest
from pgpose.cli.main import main


@pytest.mark.parametrize(("argv", "message"), [
    (["pose"], "Missing argument"),
    (["render", "--object", "box", "--bogus", "1"], "No such option"),
    (["nosuch"], "No such command"),
    (["build", "--data"], "requires an argument"),
])
def test_usage_error_is_a_message_and_exit_code_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
