# defect: a null document, not a mapping
null
