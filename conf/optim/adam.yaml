lr: 1.0e-3
lr_decay: 0.5
lr_decay_steps: 1000
grad_clip: 10.0
eps: 1.0e-8        # Adam epsilon
