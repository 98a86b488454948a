"""The CLI's shared parts: options, the progress bar, defaults, ConfigError with its flag."""

from __future__ import annotations

from dataclasses import dataclass, field

import click
import pytest
from click.testing import CliRunner
from grasplog.schemas.ground.errors import ConfigError

from grasplog import options
from grasplog.cli import cli, config_message, main


def test_a_config_error_is_shown_with_the_flag_of_its_setting():
    assert config_message(ConfigError("grasps", "must be at least 1 (got 0)")) == (
        "--grasps must be at least 1 (got 0)"
    )
    assert config_message(ConfigError("abort_cost", "must be finite")) == (
        "--abort-cost must be finite"
    )
    assert config_message(ConfigError("n_markers", "must be at least 1")).startswith("--markers ")


def test_the_error_handler_prints_a_config_error_in_one_line(capsys):
    @cli.command("probe-config-error")
    def probe() -> None:
        raise ConfigError("part_size", "must be at least 1 (got 0)")

    try:
        with pytest.raises(SystemExit) as exit_:
            main(["probe-config-error"])
    finally:
        cli.commands.pop("probe-config-error")
    assert exit_.value.code == 1
    assert capsys.readouterr().err == "grasplog: error: --part-size must be at least 1 (got 0)\n"


def _labels_command(**kw):
    @click.command()
    @options.labels_option("labels", **kw)
    def command(labels):
        click.echo(labels)

    return command


def test_labels_take_truth_or_vision_and_old_words_as_aliases():
    runner = CliRunner()
    old = _labels_command(aliases={"sim": "truth"})
    assert runner.invoke(old, []).output == "truth\n"
    assert runner.invoke(old, ["--labels", "sim"]).output == "truth\n"
    assert runner.invoke(old, ["--labels", "vision"]).output == "vision\n"
    assert "[truth|vision]" in runner.invoke(old, ["--help"]).output
    new = _labels_command()
    assert runner.invoke(new, ["--labels", "sim"]).exit_code == 2


class _FakeProgress:
    def __init__(self):
        self.rows: dict[int, dict] = {}
        self.running = False

    def start(self):
        self.running = True

    def stop(self):
        self.running = False

    def add_task(self, description, total=None, **fields):
        self.rows[len(self.rows)] = {"description": description, "total": total, **fields}
        return len(self.rows) - 1

    def update(self, task, **fields):
        self.rows[task].update(fields)


def test_one_progress_callback_draws_one_row_per_stage():
    fake = _FakeProgress()
    bars = options.Bars(fake, "reading", {"fit": "fitting M_i"})
    assert not fake.running  # nothing is drawn before the first report
    bars(3, 10)
    assert fake.running
    bars(1, 4, "fit")
    bars(2, 4, stage="fit")
    bars(5, 6, "search")
    bars.note("success 0.25")
    assert [r["description"] for r in fake.rows.values()] == ["reading", "fitting M_i", "search"]
    assert (fake.rows[0]["completed"], fake.rows[0]["total"], fake.rows[0]["note"]) == (
        3,
        10,
        "success 0.25",
    )
    assert (fake.rows[1]["completed"], fake.rows[2]["completed"]) == (2, 5)


def test_an_error_before_the_first_report_leaves_no_bar(capsys):
    """A kept bar (drawn also off a terminal) appears with the first report, so a command
    that fails before it prints its one error line and nothing else."""
    with pytest.raises(RuntimeError), options.progress_bar("x", keep=True):
        raise RuntimeError("bad --out")
    assert capsys.readouterr() == ("", "")
    with options.progress_bar("x", keep=True) as bars:
        bars(1, 2)
    assert "1/2" in capsys.readouterr().err


def test_the_progress_bar_draws_nothing_when_quiet(capsys):
    with options.progress_bar("x", quiet=True) as bars:
        bars(1, 2)
        bars(1, 2, "other")
    assert capsys.readouterr() == ("", "")


def test_defaults_come_from_the_config_dataclass():
    @dataclass
    class Config:
        size: int = 50
        names: list = field(default_factory=lambda: ["a"])
        required: int = field(default=0, init=False)

    assert options.default_of(Config, "size") == 50
    assert options.default_of(Config, "names") == ["a"]
    with pytest.raises(TypeError):
        options.default_of(Config, "missing")


def test_list_options_parse_with_one_line_errors():
    from grasplog.schemas.ground.errors import GrasplogError

    assert options.parse_numbers("1,2, 4", "--abort-points", int) == (1, 2, 4)
    with pytest.raises(GrasplogError, match="--split: expected numbers like"):
        options.parse_numbers("0.5,x", "--split")
    assert options.parse_grasp_ids(("3", "5-7,9")) == (3, 5, 6, 7, 9)
