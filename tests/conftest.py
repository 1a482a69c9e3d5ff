"""Shared fixtures."""

from __future__ import annotations

import pytest

from wl_envs.robot.params import default_robot_params


@pytest.fixture(scope="session", autouse=True)
def reference_cache(tmp_path_factory):
    """The on-demand reference cache of the whole run, in a temporary folder (never the user's):
    a custom scenario planned by one test is found by the next."""
    folder = tmp_path_factory.mktemp("wl_envs_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("WL_ENVS_CACHE", str(folder))
        yield folder / "references"


@pytest.fixture(scope="session")
def params():
    return default_robot_params()


def rejected(main, argv, capsys) -> str:
    """The last line a command line printed to stderr when it exited 2 (argparse's rejection)."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]
