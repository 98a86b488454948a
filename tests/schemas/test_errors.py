"""Errors name settings in the library and flags in the CLI (docs/architecture.md)."""

from __future__ import annotations

import pickle

import pytest
from grasplog.schemas.ground.errors import ConfigError, ResumeError, SessionError

from grasplog.cli import config_message, flag_of


def test_a_remedy_is_spelt_as_settings_in_the_library_and_as_flags_in_the_cli():
    e = ConfigError("refill", "belongs to a sequential bin", add={"bin": "sequential"})
    assert str(e) == "refill belongs to a sequential bin; set bin='sequential'"
    assert config_message(e) == "--refill belongs to a sequential bin; add --bin sequential"
    r = ResumeError("n_markers", "differs (12 markers)", leave_out=("n_markers", "seed"))
    assert str(r) == "n_markers differs (12 markers); leave n_markers and seed unset"
    assert config_message(r) == "--markers differs (12 markers); leave out --markers and --seed"
    s = SessionError("it holds a session", use={"resume": True, "out": "DIR"})
    assert str(s) == "it holds a session; set resume=True or out='DIR'"
    assert s.message + s.remedy(flag_of) == "it holds a session; use --resume or --out DIR"
    assert "--" not in str(e) + str(r) + str(s)


def test_a_resume_error_is_a_config_error_and_a_session_error():
    with pytest.raises(SessionError):
        raise ResumeError("seed", "differs", leave_out=("seed",))
    with pytest.raises(ConfigError):
        raise ResumeError("seed", "differs", leave_out=("seed",))


@pytest.mark.parametrize(
    "error",
    [
        ConfigError("grasps", "must be at least 1"),
        ConfigError("address", "names a Ray cluster", add={"backend": "ray"}),
        SessionError("plain"),
    ],
)
def test_errors_keep_their_settings_across_processes(error):
    """Workers raise them in another process: pickling keeps the option and the remedy."""
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error) and str(back) == str(error)
    assert vars(back) == vars(error)
