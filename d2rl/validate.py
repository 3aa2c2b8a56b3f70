"""Check a RunConfig against the registries (algorithms, architectures, environments) before anything runs.

It sits above config, agents, envs and nets (it imports them; none of them imports it), so the arrows run
one way: config knows no other d2rl module.
"""

from __future__ import annotations

from d2rl import agents, envs, nets
from d2rl.config import DEVICES, OBS_KINDS, RENDER_QUALITIES, Budget, ConfigError, RunConfig

POSITIVE_HP = ("updates_per_step", "batch_size", "buffer_size")
"""Integer hyperparameters that must be >= 1 wherever an algorithm has them (0 would train nothing)."""


def validate(cfg: RunConfig) -> RunConfig:
    """Raise ConfigError naming the bad value and the valid choices; return `cfg` unchanged when it is valid."""
    if cfg.algo not in agents.ALGOS:
        raise ConfigError(f"unknown algo {cfg.algo!r}; valid choices: {', '.join(agents.ALGOS)}")
    if cfg.obs not in OBS_KINDS:
        raise ConfigError(f"unknown obs {cfg.obs!r}; valid choices: {', '.join(OBS_KINDS)}")
    if cfg.device not in DEVICES and not cfg.device.startswith("cuda:"):
        raise ConfigError(f"unknown device {cfg.device!r}; valid choices: {', '.join(DEVICES)}")
    for role in ("policy", "q"):
        arch = getattr(cfg, f"{role}_arch")
        if arch not in nets.ARCHS:
            raise ConfigError(f"unknown {role} arch {arch!r}; valid choices: {', '.join(sorted(nets.ARCHS))}")
        Budget(f"{role} depth", getattr(cfg, f"{role}_depth")).check()
        Budget(f"{role} width", getattr(cfg, f"{role}_width")).check()
    Budget("steps", cfg.steps).check()
    Budget("eval_every", cfg.eval_every).check()
    Budget("eval_episodes", cfg.eval_episodes).check()
    Budget("action_repeat", cfg.action_repeat, minimum=0).check()
    Budget("srank_samples", cfg.srank_samples).check()
    if cfg.render_quality not in RENDER_QUALITIES:
        raise ConfigError(
            f"unknown render_quality {cfg.render_quality!r}; valid choices: {', '.join(RENDER_QUALITIES)}")
    if not cfg.seeds:
        raise ConfigError("seeds must name at least one seed, e.g. 0,1,2")
    for s in cfg.seeds:
        Budget("seed", s, minimum=0).check()
    if len(set(cfg.seeds)) != len(cfg.seeds):
        raise ConfigError(f"duplicate seeds in {list(cfg.seeds)}; each seed may appear once")
    envs.check_spec(cfg.env, cfg.obs)
    if cfg.obs == "pixels" and cfg.algo != "curl":
        raise ConfigError(f"obs 'pixels' needs algo 'curl', got {cfg.algo!r}; for {cfg.algo!r} use obs 'states'")
    if cfg.algo == "curl" and cfg.obs != "pixels":
        raise ConfigError("algo 'curl' learns from pixels; pass obs 'pixels'")
    family = cfg.env.split(":", 1)[0]
    if agents.goal_conditioned(cfg.algo) and family not in envs.GOAL_FAMILIES:
        flat = [a for a in agents.ALGOS if not agents.goal_conditioned(a) and a != "curl"]
        raise ConfigError(f"algo {cfg.algo!r} uses hindsight replay and needs goals, which {cfg.env!r} has not; "
                          f"goal-conditioned families: {', '.join(envs.GOAL_FAMILIES)} (e.g. fetch:FetchReach-v4), "
                          f"or a goal-less algorithm: {', '.join(flat)}")
    if getattr(agents.agent_class(cfg.algo), "hierarchical", False):  # HIRO reads the maze layout [x, y, .., t, goal]
        if family not in envs.MAZE_FAMILIES:
            raise ConfigError(f"algo {cfg.algo!r} needs a maze observation [x, y, state, t * 0.001, goal], which "
                              f"{cfg.env!r} has not; maze families: {', '.join(envs.MAZE_FAMILIES)} "
                              "(e.g. antmaze:AntMaze_UMaze-v5)")
        for role in ("policy", "q"):
            arch = getattr(cfg, f"{role}_arch")
            if getattr(nets.ARCHS[arch], "normalises_obs", False):
                raise ConfigError(f"{role} arch {arch!r} normalises the raw observation, which algo {cfg.algo!r} "
                                  "does not feed its trunks (they read [state ‖ subgoal] and [observation])")
    for role in ("policy", "q"):  # SimBa's normaliser is fitted to the raw observation vector the trunk reads
        arch = getattr(cfg, f"{role}_arch")
        raw_states = cfg.obs == "states" and not agents.goal_conditioned(cfg.algo)
        if getattr(nets.ARCHS[arch], "normalises_obs", False) and not raw_states:
            flat = [a for a in agents.ALGOS if not agents.goal_conditioned(a) and a != "curl"]
            raise ConfigError(f"{role} arch {arch!r} normalises raw state observations, which algo {cfg.algo!r} "
                              f"with obs {cfg.obs!r} does not feed its trunks; use obs 'states' with one of: "
                              f"{', '.join(flat)}")
    hp = agents.hp_class(cfg.algo).resolve(cfg.hp_dict)  # unknown hyperparameter names fail here
    for name in POSITIVE_HP:
        if hasattr(hp, name):
            Budget(f"hyperparameter {name}", getattr(hp, name)).check()
    if hasattr(hp, "start_steps"):
        Budget("hyperparameter start_steps", hp.start_steps, minimum=0).check()
    return cfg
