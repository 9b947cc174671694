# Learned guide controllers (train.py). The GuideDog-v0 section has rl-baselines3-zoo's shape
# (policy_kwargs and normalize as mappings, not strings); the other sections are the
# imitation stages. Sized for the shipped model on a 2-core machine: PPO runs on the batched env
# (training.backend: vector), 512 worlds at once.
# The one home of every value: agents/ppo/config.py declares each key's type and range only.
# A --config file of your own is merged onto this one (every key optional there); a PPO key
# this section leaves out (target_kl), or sets to null, keeps SB3's default.
GuideDog-v0:
  n_envs: 512
  n_timesteps: 6000000
  policy: MlpPolicy
  n_steps: 64
  batch_size: 8192
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [128, 128], vf: [128, 128]}
    activation_fn: tanh
    log_std_init: -1.0
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  env_kwargs: {traction: fcd}

training:
  # paper_route and paper_route_v2 are never trained on; the narrow suite teaches the stops
  scenarios: [corridor, l_turn, doorway, random_office, bend_1.0_1.2, bend_1.2_1.0, bend_1.1_1.1, bend_1.2_1.2,
              bend_1.5_1.0, side_door_0.9_1.0, side_door_1.0_1.0, side_door_1.1_1.0, side_door_0.9_1.2,
              side_door_1.0_1.2, side_door_1.1_1.2, u_turn, pillar_0.9]
  train_seeds: [0, 100000]        # episode seeds of training, demos and DAgger
  office_pool: 8                  # random_office maps per training env
  shield: false                   # single backend only: PPO's actions pass the learned controllers' braking shield
  backend: vector                 # one batched env of n_envs (guide_env/vector_env.py), or single: GuideDog-v0 processes
  eval_seed: 1000000              # held-out evaluation seeds start here
  eval_scenarios: [corridor, l_turn, doorway]
  eval_episodes: 4
  eval_controllers: [mpc, elastic, inelastic]   # the fair RCI needs these reference rows
  seed: 0
  checkpoint_every: 1000000
  keep_checkpoints: 2
  workers: 2

demos:
  expert: mpc                     # the MPC without its identification manoeuvre
  episodes: 64
  episodes_per_shard: 1
  # no random_office: each seed is a new map, whose A* and stop search can take minutes
  scenarios: [corridor, l_turn, doorway, bend_1.0_1.2, bend_1.2_1.0, bend_1.1_1.1, bend_1.2_1.2, bend_1.5_1.0,
              side_door_0.9_1.0, side_door_1.0_1.0, side_door_1.1_1.0, side_door_0.9_1.2, side_door_1.0_1.2,
              side_door_1.1_1.2, u_turn, pillar_0.9]

bc:
  epochs: 40
  batch_size: 256
  learning_rate: 0.001
  vf_coef: 0.5
  holdout: 0.1
  min_log_std: -1.6

dagger:
  rounds: 0                       # each round is MPC labelling on the single env: out of the hour's budget
  episodes: 20
  beta: 0.5                       # expert's action applied with this probability in round 1: keeps
                                  # the first rounds near states the MPC's labels are consistent in
  beta_decay: 0.5
  epochs: 20
  time_limit: 60.0

finetune:
  bc_coef: 1.0
  bc_decay_steps: 2000000
  bc_batch_size: 256
