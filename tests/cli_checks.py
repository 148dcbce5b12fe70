"""What the tests of the command line share: the check that a command failed the way a user's
mistake must fail (one line, exit status 2, no traceback)."""


def one_line_error(result, *needles):
    """The CLI failed with exit status 2 and one 'error: ...' line naming every needle, without
    a traceback; returns that line."""
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]
