# The seed's Table 5.3, configuration 2 ("Dest2 - config 2").
method: staged
eval_steps: 2
hard_weight: 0.5
soft_weight: 0.5
schedule:
  - {num_train_timesteps: 100, temperature: 2.0, epochs: 100, lr: 1.0e-4}
  - {num_train_timesteps: 100, temperature: 1.0, epochs: 80, lr: 8.0e-5}
