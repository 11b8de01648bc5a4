# @package _global_
# one context block (dilation 1) after FeatureNet's stages instead of three (dilations 1, 2, 4)
model:
  feature_net: {dilations: [1]}
