# @package model
attention: local
