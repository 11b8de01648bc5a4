# @package _global_
# eight past frames (1.4 s) instead of five (0.8 s): a past longer than the expert's 1.0-s wait at a stop line (world.stop_sign_wait_s), so that an ego at rest can see whether its wait has run; the warm-up 0.6 s shorter, so that every scene starts where it did and is the same scene
world:
  past_frames: 8
  warmup_s: 2.4
