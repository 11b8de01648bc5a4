# @package model
attention: mlp
