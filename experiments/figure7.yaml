# Figure 7 of the paper (appendix): DDPG+HER on Fetch PickAndPlace, Push, Slide; baseline vs D2RL.
# Fetch Reach is ours (not in the paper's figure): the one Fetch task a reduced budget learns, so the
# quick profile runs it alone and shows HER learning for real.
name: figure7
kind: figure
title: "Fetch with DDPG+HER (appendix): baseline vs D2RL"
claims: [9]
metric: eval/success   # the paper's Fetch panels plot success rate
metrics: [eval/success, eval/return]
envs:
  - fetch:FetchReach-v4            # not in the paper's Figure 7: the quick profile's learning check
  - fetch:FetchPickAndPlace-v4
  - fetch:FetchPush-v4
  - fetch:FetchSlide-v4
variants:
  - {label: DDPG-HER,      algo: ddpg_her, obs: states, policy_arch: mlp,  policy_depth: 3, q_arch: mlp,  q_depth: 3}
  - {label: DDPG-HER-D2RL, algo: ddpg_her, obs: states, policy_arch: d2rl, policy_depth: 4, q_arch: d2rl, q_depth: 4}
baseline: DDPG-HER
treatment: DDPG-HER-D2RL
hyperparameters:
  - algo: ddpg_her
    source: "Andrychowicz et al. 2017 (HER) with DDPG, as in openai/baselines her and TianhongDai/hindsight-experience-replay: 3 hidden layers of 256, lr 1e-3, polyak 0.95, gamma 0.98, 'future' strategy k 4, noise 0.2, random eps 0.3, action L2 1.0, 40 updates per 2-episode cycle"
    note: "names are DDPGHERParams' (d2rl/agents/ddpg_her.py); its other fields (normaliser clips 200 and 5, eps 0.01, Xavier init) are baselines' too"
    values: {batch_size: 256, lr_policy: 1.0e-3, lr_q: 1.0e-3, gamma: 0.98, tau: 0.05, exploration_noise: 0.2,
             random_eps: 0.3, action_l2: 1.0, replay_k: 4, buffer_size: 1000000, updates_per_cycle: 40,
             episodes_per_cycle: 2}
profiles:
  paper:
    steps: 1000000            # our choice (HER's 50 epochs on one worker would be 250k; Push/PickAndPlace need more)
    env_steps: {fetch:FetchReach-v4: 50000}   # our choice: HER solves Reach in ~2,000 steps with one worker
    seeds: [0, 1, 2, 3, 4]
    width: 256                # HER's own
    eval_every: 5000
    eval_episodes: 10
    start_steps: null
  quick:
    note: "Fetch Reach only, learnt for real: 6 members x 4k steps at HER's width 256, 40 updates per 100 steps (~10k member-updates). Push, PickAndPlace and Slide need about 1M+ steps with one worker (docs/agents-and-tasks.md): at a quick budget their success stays near 0, so they are left to the paper profile (the smoke profile still runs them)"
    envs: [fetch:FetchReach-v4]
    steps: 4000
    seeds: [0, 1, 2]
    width: 256                 # HER's own: D2RL is compared at the width the paper uses
    eval_every: 500
    eval_episodes: 10
    start_steps: null          # the algorithm's value (0: random_eps explores from the start, as baselines)
  evidence:
    note: >-
      The evidence budget for claim 9 (docs/paper-matrix.md, "Reduced budgets"), Fetch Reach only, and why: HER
      needs about 1M+ steps with one worker on Push, PickAndPlace and Slide (docs/agents-and-tasks.md), hours per
      seed on these 2 cores, while on Reach the quick profile learnt (3 seeds, 4,000 steps, 4.5 min for both
      variants at width 256). Here 5 packed seeds, 5,000 steps (100 episodes; 2,000 updates per run), HER's width
      256, 10 evaluation points of 10 episodes. It decides claim 9 for the one task 2 cores afford, early (sample
      efficiency), not the paper's harder tasks; a ceiling (both variants at 100% success) reads as inconclusive.
    envs: [fetch:FetchReach-v4]
    steps: 5000
    seeds: [0, 1, 2, 3, 4]
    width: 256
    eval_every: 500
    eval_episodes: 10
    start_steps: null
  paper100k:
    note: >-
      The two Fetch tasks of the paper's figure short enough for 2 CPU cores: Push and PickAndPlace,
      the baseline (HER's 3 x 256) against D2RL-4 at HER's width 256, seed 0 only, HER's single-worker
      schedule (40 updates after every 2 episodes), 100,000 environment steps (2,000 episodes), 10 evaluation
      points of 10 episodes on eval/success; Push runs on to 300,000 steps (6,000 episodes), to the point where
      the baseline's success levels off. No public report we found solves Push with one worker within these steps:
      the maintainer's run in github.com/openai/baselines/issues/591 that stands at 0.89 test success at "1,000
      episodes" was started with --num_cpu 19 (its success rates are means over 19 workers, 0.8947 = 17/19, and its
      episode count is one worker's: about 950,000 steps in all), and the "solved in 50,000-75,000 steps"
      reports in github.com/openai/baselines/issues/1040 and /1084 count one worker's steps of 16-19 worker runs.
      With one process, reports find no success: 0.0 through 18 epochs in github.com/sush1996/DDPG_Fetch/issues/1,
      "does not work at all" on FetchPush-v1 in github.com/TianhongDai/hindsight-experience-replay/issues/19 (2
      and 4 processes work), improving only after about 50 epochs on gymnasium-robotics' PickAndPlace in
      github.com/akazemipour/DDPG-HER/issues/7. Our seed 0: 0.0 at 300,000 steps, at most 0.2 after 100,000,
      as an independent reference (bench/her_reference.py) on the same seed. With 4 workers' schedule the same
      baseline and seed solve Push (profile workers4), so the failure is the schedule's, and seeds 1-4 were
      left out here: at one worker the baseline cannot pass the floor within these steps, and claim 9 is
      decided in workers4 instead. Deviations from
      the paper: one worker (HER's paper used many), 100,000 steps (Push 300,000), not the paper's x-axis; Fetch
      Slide left out (about 1M steps with one worker).
    envs: [fetch:FetchPush-v4, fetch:FetchPickAndPlace-v4]
    steps: 100000
    env_steps: {fetch:FetchPush-v4: 300000}
    seeds: [0]
    width: 256
    eval_every: 10000
    eval_episodes: 10
    start_steps: null
  workers4:
    note: >-
      Figure 7 where its baseline learns, on the one task that 2 cores afford at that schedule (one worker fails
      on Push: profile paper100k): openai/baselines' her with 4 MPI workers, emulated in one process. Each
      worker collects 2 episodes a cycle, feeds the shared normaliser, and the 40 updates a cycle average the workers' gradients of 256
      samples each, so one process with 8 episodes a cycle and batches of 4 x 256 takes the same steps (one
      replay where baselines keeps one per worker). 400,000 environment steps in all, 100,000 a worker (20 of
      baselines' one-worker epochs); the baseline and D2RL-4 on Push, 5 seeds, 20 evaluation points of 10 episodes.
      The baseline's seed 0 reaches 1.0 test success at 320,000 steps (0.0 at one worker's 300,000), so this is
      where claim 9 is to be decided. Deviations from the paper: 4 workers, not the 19 of openai/baselines' published
      Fetch runs or the paper's unstated count; Push only (PickAndPlace and Slide left for more compute); 400,000 steps.
    envs: [fetch:FetchPush-v4]
    steps: 400000
    seeds: [0, 1, 2, 3, 4]
    width: 256
    eval_every: 20000
    eval_episodes: 10
    start_steps: null
    hp: {ddpg_her: {episodes_per_cycle: 8, batch_size: 1024}}
  smoke:
    note: "plumbing check only"
    steps: 600
    seeds: [0]
    width: 32
    eval_every: 300
    eval_episodes: 2
    start_steps: null
notes:
  - "Success (is_success at the last step of an evaluation episode, eval/success) is what the figure plots; eval/return is logged beside it."
  - "The update schedule is HER's in environment steps: 40 updates after every 2 episodes (100 steps), then one Polyak step of the targets (polyak 0.95 = tau 0.05)."
  - "Fetch Reach is not in the paper's Figure 7 (PickAndPlace, Push, Slide): we add it as the cheap check that DDPG+HER and its D2RL variant learn (public runs reach 100% success in ~2,000 steps with one worker); it is the only env of the quick profile."
  - "Fetch Slide HER runs are shared with Figure 5's panel (same config, same config_hash) when the profiles agree (paper: 1M both)."
  - "DDPG+HER as openai/baselines her runs it: the normaliser learns once per stored batch of episodes from their HER-sampled transitions and starts at mean 0, std 1; actor and critic gradients are taken on the same parameters, then both applied (tests/test_ddpg_her.py). What still differs: updates begin once the replay holds one minibatch (256 transitions: the third cycle of 2 x 50 steps), where baselines trains from the first cycle, sampling with replacement; one worker (baselines' published Fetch runs use several MPI workers, each with its own rollouts)."
