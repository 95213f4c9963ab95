# auvms benchmark: the paper's uncertain-condition scenario as it is (config/auvms.yaml).
extends: ../auvms.yaml
benchmark: {}
