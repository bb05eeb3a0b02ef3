"""hmdp-train: every hyperparameter against its type and range, and --export checked before training."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from agents.training.cli import main  # noqa: E402
from agents.training.hyperparams import DEFAULT_HYPERPARAMS, RANGES, check_hyperparameter, hyperparams  # noqa: E402


@pytest.mark.parametrize(
    "algo, item, message",
    [
        ("ppo", "learning_rate=-0.001", "--hp: learning_rate: expected a number in (0, ∞), got -0.001"),
        ("ppo", "batch_size=1.5", "--hp: batch_size: expected an integer, got 1.5"),
        ("ppo", "n_steps=0", "--hp: n_steps: expected an integer in [1, ∞), got 0"),
        ("dqn", "gamma=2", "--hp: gamma: expected a number in [0, 1], got 2"),
        (
            "dqn",
            "exploration_final_eps=1.5",
            "--hp: exploration_final_eps: expected a number in [0, 1], got 1.5",
        ),
        ("maskable-ppo", "clip_range=0", "--hp: clip_range: expected a number in (0, ∞), got 0"),
        ("maskable-ppo", "normalize_advantage=1", "--hp: normalize_advantage: expected true or false, got 1"),
        ("dqn", "learning_starts=true", "--hp: learning_starts: expected an integer, got True"),
        ("ppo", "rollout_buffer_class=1", "--hp: rollout_buffer_class: cannot be set with --hp"),
    ],
)
def test_a_hyperparameter_of_the_wrong_type_or_range_is_refused_before_any_work(
    algo, item, message, tmp_path, capsys
):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as error:
        main(["--algo", algo, "--hp", item, "--out", str(out)])
    assert error.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()  # no empty --out left behind


def test_every_default_passes_its_own_check_and_every_range_is_used():
    for defaults in DEFAULT_HYPERPARAMS.values():
        for key, value in defaults.items():
            assert check_hyperparameter(key, value) == value
    assert hyperparams("ppo", ["clip_range_vf=null", "target_kl=0.02"])["target_kl"] == 0.02
    assert all(len(spec) == 4 for spec in RANGES.values())


def test_export_into_a_file_is_refused_before_training(tmp_path, capsys):
    blocker = tmp_path / "FILE"
    blocker.write_text("")
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as error:
        main(["--algo", "dqn", "--out", str(out), "--export", str(blocker / "m.zip")])
    assert error.value.code == 2
    assert (
        f"--export: {blocker} is a file, so {blocker / 'm.zip'} cannot be written" in capsys.readouterr().err
    )
    assert not out.exists()


@pytest.mark.slow
def test_export_without_validations_names_only_the_files_it_wrote(tmp_path, capsys):
    export = tmp_path / "new" / "folders" / "m.zip"
    argv = [
        "--algo",
        "ppo",
        "--timesteps",
        "64",
        "--hp",
        "n_steps=64",
        "--hp",
        "batch_size=32",
        "--eval-freq",
        "0",
    ]
    assert main([*argv, "--no-progress", "--out", str(tmp_path / "run"), "--export", str(export)]) == 0
    printed = capsys.readouterr().out
    assert (
        export.is_file() and export.with_suffix(".json").is_file() and not export.with_suffix(".png").exists()
    )
    assert "m.json" in printed and "m.png" not in printed
