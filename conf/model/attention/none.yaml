# @package model
attention: none
