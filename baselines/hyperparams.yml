# Settings of the deep arms of sar-pz, in the format of RL Baselines3 Zoo's hyperparams/<algo>.yml:
# one mapping per arm, env id -> settings. "SAR-v0-paper" is sar_pz/SAR-v0 on the paper map;
# "SAR-v0" is every other world (tuned on benchmarks.tune.GENERATED, a generated 10 x 10 world).
# Zoo keys: policy, n_timesteps (the budget the settings were tuned at; the benchmarks set their
# own), n_envs (copies in one DummyVecEnv), policy_kwargs, env_wrapper, vec_env_wrapper; the rest
# are the algorithm's own arguments. A "# tuned:" line gives the command that reproduces an entry.
ppo:
  # tuned: sar-pz bench tune --arm ppo --world paper --trials 6 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 6 trials (6 completed): objective -31.0
  SAR-v0-paper:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 64
    batch_size: 256
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    learning_rate: 0.00013449326615130812
    ent_coef: 0.0010975815419380158
    clip_range: 0.3
    policy_kwargs: {net_arch: [64, 64]}
  # tuned: sar-pz bench tune --arm ppo --world generated --trials 4 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 4 trials (4 completed): objective -51.0
  SAR-v0:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 64
    batch_size: 64
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    learning_rate: 0.0025764274297183742
    ent_coef: 0.0015204621342268868
    clip_range: 0.1
    policy_kwargs: {net_arch: [64, 64]}
a2c:
  # tuned: sar-pz bench tune --arm a2c --world paper --trials 6 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 6 trials (6 completed): objective -31.0
  SAR-v0-paper:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 32
    gamma: 0.95
    gae_lambda: 1.0
    learning_rate: 0.0005899745093938507
    ent_coef: 0.006750312521595928
    normalize_advantage: true
    policy_kwargs: {net_arch: [128, 128]}
  # tuned: sar-pz bench tune --arm a2c --world generated --trials 4 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 4 trials (4 completed): objective -33.0
  SAR-v0:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 32
    gamma: 0.95
    gae_lambda: 1.0
    learning_rate: 0.0005899745093938507
    ent_coef: 0.006750312521595928
    normalize_advantage: true
    policy_kwargs: {net_arch: [128, 128]}
dqn:
  # tuned: sar-pz bench tune --arm dqn --world paper --trials 6 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 6 trials (6 completed): objective -55.0
  SAR-v0-paper:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    gamma: 0.98
    learning_rate: 0.00042246380742484593
    batch_size: 128
    buffer_size: 10000
    learning_starts: 5000
    train_freq: 4
    target_update_interval: 5000
    exploration_fraction: 0.6871710053396584
    exploration_final_eps: 0.1618401272011775
    policy_kwargs: {net_arch: [128, 128]}
  # tuned: sar-pz bench tune --arm dqn --world generated --trials 4 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 4 trials (4 completed): objective -61.0
  SAR-v0:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    gamma: 0.98
    learning_rate: 0.00042246380742484593
    batch_size: 128
    buffer_size: 10000
    learning_starts: 5000
    train_freq: 4
    target_update_interval: 5000
    exploration_fraction: 0.6871710053396584
    exploration_final_eps: 0.1618401272011775
    policy_kwargs: {net_arch: [128, 128]}
maskable-ppo:
  # tuned: sar-pz bench tune --arm maskable-ppo --world paper --trials 6 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 6 trials (6 completed): objective -55.0
  SAR-v0-paper:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 64
    batch_size: 256
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    learning_rate: 0.00013449326615130812
    ent_coef: 0.0010975815419380158
    clip_range: 0.3
    policy_kwargs: {net_arch: [64, 64]}
  # tuned: sar-pz bench tune --arm maskable-ppo --world generated --trials 4 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 4 trials (4 completed): objective -26.0
  SAR-v0:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 64
    batch_size: 256
    n_epochs: 4
    gamma: 0.98
    gae_lambda: 0.95
    learning_rate: 0.0025341933494427904
    ent_coef: 0.029652381978772967
    clip_range: 0.1
    policy_kwargs: {net_arch: [128, 128]}
ppo-att:
  # tuned: ppo's settings, from sar-pz bench tune --arm ppo --world paper --trials 6 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 6 trials (6 completed): objective -31.0
  SAR-v0-paper:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 64
    batch_size: 256
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    learning_rate: 0.00013449326615130812
    ent_coef: 0.0010975815419380158
    clip_range: 0.3
    policy_kwargs: {net_arch: [64, 64]}
    mask_hazards: true
  # tuned: ppo's settings, from sar-pz bench tune --arm ppo --world generated --trials 4 --steps 20000 --evals 4 --reward dense --seed 0 --write  # best of 4 trials (4 completed): objective -51.0
  SAR-v0:
    policy: MlpPolicy
    n_timesteps: 20000.0
    n_envs: 8
    n_steps: 64
    batch_size: 64
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    learning_rate: 0.0025764274297183742
    ent_coef: 0.0015204621342268868
    clip_range: 0.1
    policy_kwargs: {net_arch: [64, 64]}
    mask_hazards: true
hrl-ppo:
  SAR-v0-paper:
    policy: MlpPolicy
    n_timesteps: 50000.0
    gamma: 0.98
    ent_coef: 0.01
    n_steps: 512
    batch_size: 64
    worker_n_steps: [512, 64, 64]
    option_credit: none  # or next: the next option's value at a hand-over (README, hrl-ppo ablation)
    explore_bonus: 0.0  # beta of EXPLORE's count bonus beta / sqrt(visits) (README, hrl-ppo ablation)
  SAR-v0:
    policy: MlpPolicy
    n_timesteps: 50000.0
    gamma: 0.98
    ent_coef: 0.01
    n_steps: 512
    batch_size: 64
    worker_n_steps: [512, 64, 64]
    option_credit: none  # or next: the next option's value at a hand-over (README, hrl-ppo ablation)
    explore_bonus: 0.0  # beta of EXPLORE's count bonus beta / sqrt(visits) (README, hrl-ppo ablation)
