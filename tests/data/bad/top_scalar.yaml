# defect: a scalar, not a mapping
just some text
