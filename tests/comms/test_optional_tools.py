"""MAVProxy and MAVSDK, which the README's test command installs: required when ``CI`` is set
(missing fails the test), a skip that says how to install them otherwise."""

import builtins

import pytest
import udp_helpers


def _hide_mavproxy(monkeypatch):
    monkeypatch.setattr(udp_helpers.shutil, "which", lambda *a, **k: None)
    monkeypatch.setattr(udp_helpers.importlib.util, "find_spec", lambda *a, **k: None)


def _hide_mavsdk(monkeypatch):
    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "mavsdk":
            raise ImportError("hidden by the test")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)
    monkeypatch.setattr(udp_helpers.importlib, "import_module", lambda n: fake(n))


@pytest.mark.parametrize(
    "hide,get", [(_hide_mavproxy, "mavproxy_script"), (_hide_mavsdk, "mavsdk_module")]
)
def test_a_missing_tool_fails_under_ci_and_skips_truthfully_otherwise(monkeypatch, hide, get):
    hide(monkeypatch)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="required when CI is set"):
        getattr(udp_helpers, get)()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception) as skipped:
        getattr(udp_helpers, get)()
    msg = str(skipped.value)
    assert "not installed here" in msg and "README's test command runs" in msg
    assert "pip install" in msg


def test_the_installed_tools_are_found():
    """This machine has both (the suite's own MAVLink tests depend on it)."""
    assert udp_helpers.mavproxy_script().endswith("mavproxy.py")
    assert udp_helpers.mavsdk_module().__name__ == "mavsdk"
