"""Where the demo finds its browser tooling (stewart_ros.viz.screenshot.browser_directory): an install
without it takes no screenshot and says why, which is not a failure of the run."""

import pytest

from stewart_ros.viz import screenshot


def test_the_environment_names_a_browser_directory_first(tmp_path, monkeypatch):
    (tmp_path / "node_modules" / "playwright-core").mkdir(parents=True)
    (tmp_path / "screenshot.js").write_text("// stand-in")
    monkeypatch.setenv(screenshot.BROWSER_ENV, str(tmp_path))
    monkeypatch.setattr(screenshot.shutil, "which", lambda name: "/usr/bin/node")
    assert screenshot.browser_directory() == tmp_path


def test_without_node_the_screenshot_is_missing_not_failed(tmp_path, monkeypatch):
    monkeypatch.setenv(screenshot.BROWSER_ENV, str(tmp_path))
    monkeypatch.setattr(screenshot.shutil, "which", lambda name: None)
    with pytest.raises(screenshot.BrowserMissing) as missing:
        screenshot.browser_directory()
    assert str(tmp_path) in str(missing.value) and "npm ci" in str(missing.value)
    assert isinstance(missing.value, screenshot.ScreenshotError)


def test_a_directory_without_node_modules_is_passed_over(tmp_path, monkeypatch):
    (tmp_path / "screenshot.js").write_text("// stand-in")
    monkeypatch.setenv(screenshot.BROWSER_ENV, str(tmp_path))
    monkeypatch.setattr(screenshot.shutil, "which", lambda name: "/usr/bin/node")
    try:
        found = screenshot.browser_directory()
    except screenshot.BrowserMissing:
        return  # no other directory has the modules either
    assert found != tmp_path  # the source tree's (`make browser`) or the installed one
