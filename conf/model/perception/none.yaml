# @package model
perception: none
