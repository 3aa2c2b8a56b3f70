# Beyond the paper (issue 18): SAC with the paper's trunks beside SimBa (Lee et al. 2024) and BroNet
# (Nauman et al. 2024), same agent, same budget, same statistics. Parameter counts per seed (policy + twin
# Q, HalfCheetah-v5 obs 17 act 6; `python -m d2rl.nets --params --obs 17 --act 6 --width 64 mlp:2 ...`):
#   width 64 (evidence):  MLP-2 17,614   D2RL-4 54,670   ResNet-4 42,574   SimBa 105,166   BroNet 48,398
#   width 256 (paper):    MLP-2 217,870  D2RL-4 661,006  ResNet-4 612,622  SimBa 1,600,270 BroNet 685,070
# ResNet-4 and BroNet (1-block policy, 2-block Q, as published) are matched to 0.78-1.04x of
# D2RL-4; SimBa's smallest network (1 block each, 4x-wide inner layer) has 1.9-2.4x, and MLP-2 is the paper's
# baseline at 0.3x: matching those two needs a per-variant width, which the schema does not have (notes).
name: modern
kind: figure
title: "SAC on HalfCheetah: MLP-2, D2RL-4, ResNet-4, SimBa, BroNet"
claims: [10]         # ours, beyond the paper: which architecture wins at this budget (analysis/claims.py)
metric: eval/return
envs:
  - gym:HalfCheetah-v5
variants:
  - {label: MLP-2,    algo: sac, obs: states, policy_arch: mlp,    policy_depth: 2, q_arch: mlp,    q_depth: 2}
  - {label: D2RL-4,   algo: sac, obs: states, policy_arch: d2rl,   policy_depth: 4, q_arch: d2rl,   q_depth: 4}
  - {label: ResNet-4, algo: sac, obs: states, policy_arch: resnet, policy_depth: 4, q_arch: resnet, q_depth: 4}
  - {label: SimBa,    algo: sac, obs: states, policy_arch: simba,  policy_depth: 1, q_arch: simba,  q_depth: 1}
  - {label: BroNet,   algo: sac, obs: states, policy_arch: bronet, policy_depth: 1, q_arch: bronet, q_depth: 2}
baseline: MLP-2
treatment: D2RL-4
comparisons:
  - [MLP-2, D2RL-4]
  - [ResNet-4, D2RL-4]
  - [D2RL-4, SimBa]
  - [D2RL-4, BroNet]
  - [BroNet, SimBa]
hyperparameters:
  - algo: sac
    source: "D2RL paper, appendix table 'Hyperparameters used for SAC in all the experiments' (every variant)"
    values: {batch_size: 256, lr_policy: 3.0e-4, lr_q: 3.0e-4, lr_alpha: 1.0e-4, gamma: 0.99, init_alpha: 0.1}
  - algo: sac
    source: "not in the paper: Haarnoja et al. 2018 as in pranz24/pytorch-soft-actor-critic (every variant)"
    values: {tau: 0.005, target_entropy_scale: 1.0, buffer_size: 1000000, start_steps: 10000, updates_per_step: 1}
profiles:
  paper:
    note: "one SAC recipe (D2RL's) for every trunk: the published SimBa/BroNet settings are in notes, not applied"
    steps: 1000000
    seeds: [0, 1, 2, 3, 4]
    width: 256                 # D2RL's Gym width; SimBa publishes actor 128 / critic 512, BroNet 256 / 512
    eval_every: 10000
    eval_episodes: 10
    start_steps: null
  evidence:
    note: "one task, 5 packed seeds, width 64, 16k steps: ~1 h by the cost model at --max-concurrent 1 (it prices simba/bronet as plain MLPs; bench/README.md has their measured cost)"
    steps: 16000
    seeds: [0, 1, 2, 3, 4]
    width: 64
    eval_every: 1600
    eval_episodes: 10
    start_steps: 4000
  quick:
    steps: 4000
    seeds: [0, 1]
    width: 32
    eval_every: 1000
    eval_episodes: 3
    start_steps: 1000
  smoke:
    steps: 600
    seeds: [0]
    width: 16
    eval_every: 300
    eval_episodes: 2
    start_steps: 200
notes:
  - "Architectures (d2rl/nets.py): SimBa = running observation normalisation, Dense, residual blocks x + Dense_W(ReLU(Dense_4W(LN(x)))), final LN, linear head (scale_rl); BroNet = ReLU(LN(Dense(x))), blocks x + LN(Dense(ReLU(LN(Dense(x))))), linear head (jaxrl BRO). Each keeps its paper's initialisation; MLP-2, D2RL-4 and ResNet-4 use SAC's init (Xavier, the D2RL authors')."
  - "Agent-level differences kept from our SAC for every variant: one policy head gives mean and log-std, the log-std clamped to [-5, 2] (SimBa and BRO: separate heads, tanh-rescaled to [-10, 2])."
  - "Depths: SimBa 1 block for policy and Q (the published critic has 2, but 1 keeps it nearest the others' size); BroNet 1-block policy and 2-block Q, as published."
  - "Not matched by the schema: a profile has one width for every variant (policy_width/q_width per profile, not per variant), so SimBa (1.9-2.4x D2RL-4's parameters) and MLP-2 (0.3x) are not at matched counts; a per-variant width (or width scale) in d2rl/experiments would allow it."
  - "Published settings NOT applied (hyperparameters are per algorithm in this schema, and every variant is SAC): SimBa SAC: AdamW weight decay 1e-2, lr 1e-4, initial alpha 0.01, target entropy -|A|/2, actor 1 block of 128, critic 2 blocks of 512. BroNet (BRO): AdamW, lr 3e-4, critic width 512 / 2 blocks, actor 256 / 1 block, replay ratio 10 (2 in the fast variant), plus BRO's optimism and quantile critic. Our SAC has no AdamW option: adding one would change the identity of every logged SAC run."
  - "Evidence budget: one task (HalfCheetah-v5, where our SAC at width 256 reaches 3646 +- 109 at 50k steps, results/evidence/fidelity-sb3), width 64, 16k steps (4k uniform-random), 10 evaluation points of 10 episodes; a statement about this budget only, early in learning."
