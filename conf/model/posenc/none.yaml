# @package model
posenc: none
