# The one-shot pipeline: collect, learn the DFA and the surrogate, plan, transfer, each once
# (conf/train.yaml, `loop`).
mode: once
