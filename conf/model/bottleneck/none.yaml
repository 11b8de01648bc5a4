# @package model
bottleneck: none
