lr: 1.0e-3
schedule: exp      # exp: times lr_decay every lr_decay_steps | cosine: half a cosine to 0 at trainer.steps
lr_decay: 0.5
lr_decay_steps: 1000
grad_clip: 10.0
eps: 1.0e-8        # Adam epsilon
