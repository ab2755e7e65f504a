"""``controller.commands.demo.sim_device_process``: the one start/stop of the emulator process."""

from __future__ import annotations

import pytest

from controller.commands.demo import EmulatorStartError, emulator_on_pty, sim_device_process
from controller.errors import CliError
from controller.exit_codes import ExitCode


def test_the_process_is_gone_after_the_block_even_on_an_error() -> None:
    with pytest.raises(RuntimeError, match="test body failed"):  # noqa: PT012
        with sim_device_process("--scene", "figurine", "--listen", "pty") as (proc, urls):
            assert urls[0].startswith("/dev/")
            assert proc.poll() is None
            raise RuntimeError("test body failed")
    assert proc.poll() is not None  # SIGTERM'd and waited for
    assert proc.stdout is not None
    assert proc.stdout.closed


def test_a_process_that_does_not_start_names_the_cause() -> None:
    with pytest.raises(EmulatorStartError, match="nope"), sim_device_process("--scene", "nope"):
        pass


def test_the_demo_reports_a_failed_start_as_a_device_error() -> None:
    with pytest.raises(CliError) as caught, emulator_on_pty("nope", 0):
        pass
    assert caught.value.code == ExitCode.DEVICE
    assert "the emulator did not start" in str(caught.value)
