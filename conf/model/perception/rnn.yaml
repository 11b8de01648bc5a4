# @package model
perception: rnn
