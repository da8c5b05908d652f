# @package noise
kind: none
