"""`d2rl-sweep run`: bad input exits 2 naming the value and the choices, and creates nothing."""

import pytest

from d2rl.cli import main

BAD = [
    (["--algo", "ppo"], "unknown algo 'ppo'; valid choices: sac, td3, ddpg, curl"),
    (["--env", "atari:Pong"], "atari"),
    (["--env", "gym:NoSuchEnv-v0"], "NoSuchEnv-v0"),
    (["--env", "dmc:cheetah-fly"], "cheetah-fly"),
    (["--env", "robosuite:TwoArmLift"], "environment family 'robosuite' is declared but not implemented yet"),
    (["--algo", "ddpg_her", "--env", "gym:Pendulum-v1"], "algo 'ddpg_her' uses hindsight replay and needs goals, "
     "which 'gym:Pendulum-v1' has not; goal-conditioned families: fetch"),
    (["--algo", "sac_her", "--env", "dmc:cheetah-run"], "or a goal-less algorithm: sac, td3, ddpg"),
    (["--env", "fetch:FetchPull-v4"], "unknown Fetch task 'FetchPull' in fetch:FetchPull-v4; valid tasks: FetchReach, "
     "FetchPush, FetchPickAndPlace, FetchSlide"),
    (["--env", "gym:FetchReach-v4"], "gym:FetchReach-v4 is a goal-conditioned env with dict observations "
     "(observation, achieved_goal, desired_goal), which the gym family does not take; for this task use "
     "fetch:FetchReach-v4 (goal-conditioned families: fetch"),
    (["--arch", "densenet"], "unknown policy arch 'densenet'; valid choices: bronet, d2rl, mlp, resnet, simba"),
    (["--depth", "0"], "--depth must be >= 1, got 0"),
    (["--q-depth", "-2"], "--q-depth must be >= 1, got -2"),
    (["--width", "0"], "--width must be >= 1, got 0"),
    (["--steps", "0"], "steps must be >= 1, got 0"),
    (["--steps", "1e5"], "expected an integer, got '1e5'"),
    (["--seeds", "0,x"], "malformed seeds '0,x'"),
    (["--seeds", "1,1"], "duplicate seeds"),
    (["--seeds", "-1"], "seeds must be non-negative integers"),
    (["--obs", "pixels", "--env", "dmc:cartpole-swingup"], "obs 'pixels' needs algo 'curl'"),
    (["--obs", "rgb"], "unknown obs 'rgb'"),
    (["--hp", "learning_rate=3"], "unknown hyperparameter(s) ['learning_rate']"),
    (["--precision", "fp16"], "unknown precision 'fp16'; valid choices: fp32, bf16"),
    (["--updates-per-step", "0"], "hyperparameter updates_per_step must be >= 1, got 0"),
    (["--batch-size", "0"], "hyperparameter batch_size must be >= 1, got 0"),
    (["--render-quality", "ultra"], "unknown render_quality 'ultra'; valid choices: fast, paper"),
    (["--tracking-uri", "ftp://x"], "unsupported tracking URI"),
    (["--tracking-uri", "http://127.0.0.1:9"], "unreachable"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exits_2_and_writes_nothing(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    with pytest.raises(SystemExit) as e:
        main(["run", "--steps", "10", *args] if "--steps" not in args else ["run", *args])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert list(tmp_path.iterdir()) == [], "bad input must not create files"


def test_cli_run_end_to_end(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'store' / 'mlflow.db'}"
    code = main(["run", "--algo", "td3", "--env", "gym:Pendulum-v1", "--arch", "d2rl", "--depth", "2", "--width",
                 "16", "--seeds", "0,1", "--steps", "300", "--start-steps", "100", "--batch-size", "32",
                 "--eval-every", "150", "--eval-episodes", "1", "--tracking-uri", uri, "--no-progress"])
    assert code == 0
    out = capsys.readouterr().out
    assert out.count("FINISHED") == 2
    from mlflow.tracking import MlflowClient

    c = MlflowClient(uri)
    exp = c.get_experiment_by_name("d2rl")
    runs = c.search_runs([exp.experiment_id])
    assert sorted(r.info.run_name for r in runs) == ["td3-d2rl2-Pendulum-v1-s0", "td3-d2rl2-Pendulum-v1-s1"]
    r = runs[0]
    for tag in ("algo", "env", "policy_arch", "q_arch", "policy_depth", "q_depth", "width", "seed", "git_commit",
                "versions", "config_hash"):
        assert tag in r.data.tags
    assert r.data.params["cfg.steps"] == "300"
    arts = {a.path for a in c.list_artifacts(r.info.run_id)}
    assert arts == {"weights.safetensors", "config.json"}
    assert exp.artifact_location.startswith((tmp_path / "store").as_uri())
    assert not (tmp_path / "mlruns").exists()
    from safetensors.torch import load_file

    w = load_file(c.download_artifacts(r.info.run_id, "weights.safetensors", str(tmp_path)))
    assert any(k.startswith("actor.") for k in w) and w["q.net.head.weight"].shape[0] == 2
