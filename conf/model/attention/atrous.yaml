# @package model
attention: atrous
