# @package model
posenc: fourier
