# @package _global_
# the recipe as configured in conf/ at the row's commit (each other file here is this plus one change)
