# defect: only comments, no show
# version: 1
