# @package _global_
# The recipe as configured (conf/): every lever below is this plus one change. `ablate-train -m experiment=recipe`
# trains them all; `ablate-report --recipe docs/recipe.md` turns that sweep into the recipe's own ablation table.
