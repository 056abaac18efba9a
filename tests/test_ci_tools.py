"""The helpers that turn a missing tool into a skip locally and a failure under CI."""

import pytest

from conftest import in_ci, require, require_module, require_tool


@pytest.mark.parametrize("value, expected", [
    ("true", True), ("1", True), ("yes", True), ("", False), ("false", False), ("0", False),
])
def test_in_ci_reads_the_ci_variable(monkeypatch, value, expected):
    monkeypatch.setenv("CI", value)
    assert in_ci() is expected


def test_missing_tool_skips_outside_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="'no-such-tool-xyz' is not available"):
        require_tool("no-such-tool-xyz", hint="install it")
    with pytest.raises(pytest.skip.Exception, match="no_such_package_xyz"):
        require_module("no_such_package_xyz", hint="pip install it")


def test_missing_tool_fails_under_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI is set"):
        require_tool("no-such-tool-xyz", hint="install it")
    with pytest.raises(pytest.fail.Exception, match="CI is set"):
        require_tool("chromium", path="", hint="find_chromium() found nothing")
    with pytest.raises(pytest.fail.Exception, match="no_such_package_xyz"):
        require_module("no_such_package_xyz", hint="pip install it")


def test_present_tool_is_returned(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert require("a thing", "/usr/bin/thing", "hint") == "/usr/bin/thing"
    assert require_module("json", hint="stdlib").dumps([1]) == "[1]"
