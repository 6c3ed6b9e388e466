# Settings of the deep arms of sar-pz, in the format of RL Baselines3 Zoo's hyperparams/<algo>.yml:
# one mapping per arm, env id -> settings. "SAR-v0-paper" is sar_pz/SAR-v0 on the paper map;
# "SAR-v0" is every other world. Zoo keys: policy, n_timesteps (the budget the settings were
# tuned at), policy_kwargs, env_wrapper; the rest are the algorithm's own arguments.
# Not yet tuned: these are the untuned settings of version 0.
ppo:
  SAR-v0-paper: &ppo
    policy: MlpPolicy
    n_timesteps: !!float 5e4
    gamma: 0.98
    ent_coef: 0.01
    n_steps: 512
    batch_size: 64
  SAR-v0: *ppo
a2c:
  SAR-v0-paper: &a2c
    policy: MlpPolicy
    n_timesteps: !!float 5e4
    gamma: 0.98
    ent_coef: 0.01
  SAR-v0: *a2c
dqn:
  SAR-v0-paper: &dqn
    policy: MlpPolicy
    n_timesteps: !!float 5e4
    gamma: 0.98
    train_freq: 4
    target_update_interval: 500
    exploration_fraction: 0.45
    exploration_final_eps: 0.01
    buffer_size: 100000
    learning_starts: 1000
  SAR-v0: *dqn
maskable-ppo:
  SAR-v0-paper: &mppo
    policy: MlpPolicy
    n_timesteps: !!float 5e4
    gamma: 0.98
    ent_coef: 0.01
    n_steps: 512
    batch_size: 64
  SAR-v0: *mppo
ppo-att:
  SAR-v0-paper: &ppoatt
    policy: MlpPolicy
    n_timesteps: !!float 5e4
    gamma: 0.98
    ent_coef: 0.01
    n_steps: 512
    batch_size: 64
    mask_hazards: true
  SAR-v0: *ppoatt
hrl-ppo:
  SAR-v0-paper: &hrlppo
    policy: MlpPolicy
    n_timesteps: !!float 5e4
    gamma: 0.98
    ent_coef: 0.01
    n_steps: 512
    batch_size: 64
    worker_n_steps: [512, 64, 64]
  SAR-v0: *hrlppo
