# The seed's Table 5.3, configuration 1 ("Dest2 - config 1"): two stages in eps space.
# Full size: the seed's epochs. For the small CPU size, scale with --epochs-scale in
# experiments/run.py or set each stage's `steps`.
method: staged
eval_steps: 2
hard_weight: 0.5
soft_weight: 0.5
schedule:
  - {num_train_timesteps: 100, temperature: 2.0, epochs: 50, lr: 1.0e-4}
  - {num_train_timesteps: 50, temperature: 1.5, epochs: 40, lr: 8.0e-5}
