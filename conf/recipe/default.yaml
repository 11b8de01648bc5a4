# @package _global_
# the recipe as configured in conf/ (each other file here is this plus one change)
