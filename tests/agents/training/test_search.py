"""The hyperparameter search: trials are training runs, the study continues where it stopped."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from agents.training.search import SEARCH_SPACES, trial_value  # noqa: E402
from agents.training.search_cli import main  # noqa: E402


def test_a_trial_is_scored_on_its_last_two_validations():
    evaluations = [{"success_rate": r} for r in (0.2, 0.9, 0.5, 0.7)]
    assert trial_value(evaluations) == pytest.approx(0.6)
    assert trial_value(evaluations[:1]) == pytest.approx(0.2)


@pytest.mark.parametrize("algo", SEARCH_SPACES)
def test_every_sampled_point_is_a_valid_set_of_hyperparameters(algo):
    import optuna

    from agents.training.hyperparams import hyperparams

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(20):
        trial = study.ask()
        hp = SEARCH_SPACES[algo](trial)
        study.tell(trial, 0.0)
        overrides = [f"{key}={json.dumps(value)}" for key, value in hp.items() if key != "policy_kwargs"]
        overrides.append(f"net_arch={json.dumps(hp['policy_kwargs']['net_arch'])}")
        assert {**hyperparams(algo, overrides)} == {**hyperparams(algo, []), **hp}


@pytest.mark.slow
def test_a_small_search_writes_its_trials_and_continues_when_rerun(tmp_path, capsys):
    out = tmp_path / "search"
    argv = ["--algo", "ppo", "--out", str(out), "--timesteps", "512", "--eval-freq", "256"]
    argv += ["--eval-episodes", "2", "--startup-trials", "1"]
    assert main([*argv, "--trials", "2"]) == 0
    first = json.loads((out / "search.json").read_text())
    assert [t["number"] for t in first["trials"]] == [0, 1]
    assert all(t["state"] in ("COMPLETE", "PRUNED") for t in first["trials"])
    assert (out / "trial_000" / "config.json").is_file() and (
        out / "trial_001" / "evaluations.json"
    ).is_file()
    assert first["best"]["number"] in (0, 1) and "Best trial of ppo" in capsys.readouterr().out
    assert main([*argv, "--trials", "3"]) == 0  # the same study, one trial more
    second = json.loads((out / "search.json").read_text())
    assert [t["number"] for t in second["trials"]] == [0, 1, 2]
    assert second["trials"][:2] == first["trials"]


def test_bad_search_arguments_name_the_argument(tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        main(["--algo", "ppo", "--out", str(tmp_path / "s"), "--timesteps", "100", "--eval-freq", "500"])
    assert error.value.code == 2 and "--eval-freq: 500 exceeds --timesteps 100" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()
